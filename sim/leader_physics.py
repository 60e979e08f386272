"""Rigid-body dynamics of the GELLO leader's joints, one decoupled axis per servo.

Each joint is ``I q'' = tau_motor + tau_external - b q' - tau_friction + tau_limit`` with
the reflected gearbox inertia folded into ``I``. A GELLO's links are light 3D-printed
parts on geared XL330s, so the coupling between joints is small next to the servo's own
friction; modelling the axes independently keeps a step at a few tens of microseconds,
which the pty transport needs to answer inside a millisecond. Gravity is not modelled.

Integration is semi-implicit Euler at a fixed internal step: the velocity update treats
every dissipative term (viscous, smoothed Coulomb friction as a secant damping, joint-limit
damping, back-EMF) implicitly, so stiff friction never chatters; springs (hand, limits,
position servo) stay explicit, which is stable for ``omega * dt`` well below 2 at the
default 1 ms step.

Motor model, per the X-series control modes:

- torque off, or a tripped Bus Watchdog in current mode: no current (freely backdrivable);
- mode 0 (current): ``i = clip(Goal Current, +-Current Limit)``;
- modes 3/4 (position): ``i = clip(kp e - kd w, +-Current Limit)``, ``e`` the shaft error;
- mode 5 (current-based position): as 3, clipped to ``+-min(|Goal Current|, Current Limit)``;
- other modes (velocity, PWM) are not modelled and produce no current.

The joint torque is ``sign * k_t * i``: the motor turns its shaft, and the shaft angle is
``sign * (q + offset)`` in the arm's joint coordinates (the planted calibration).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gelloforce.control.dynamixel.constants import OperatingMode

# The operating modes as plain ints: comparing an int array with an IntEnum member costs
# ~3 us more per comparison than with an int, and ``step`` makes four per call.
_MODE_CURRENT = int(OperatingMode.CURRENT)
_MODE_POSITION = int(OperatingMode.POSITION)
_MODE_EXTENDED_POSITION = int(OperatingMode.EXTENDED_POSITION)
_MODE_CURRENT_BASED_POSITION = int(OperatingMode.CURRENT_BASED_POSITION)


@dataclass(frozen=True)
class LeaderPhysicsConfig:
    """Per-joint mechanical parameters; every tuple has one entry per servo."""

    #: Link plus reflected rotor inertia (kg m^2).
    inertia_kg_m2: tuple[float, ...] = (8e-4, 8e-4, 5e-4, 4e-4, 2e-4, 2e-4, 1e-4, 5e-5)
    #: Viscous damping of the gearbox (Nm s/rad).
    damping_nms_per_rad: tuple[float, ...] = (2e-3,) * 7 + (1e-3,)
    #: Coulomb friction (Nm), smoothed with tanh(w / friction_smoothing_rad_s).
    coulomb_friction_nm: tuple[float, ...] = (0.01,) * 7 + (0.004,)
    #: Mechanical stops (rad, joint coordinates): Panda-like for the arm, trigger travel.
    lower_limit_rad: tuple[float, ...] = (
        -2.8973,
        -1.7628,
        -2.8973,
        -3.0718,
        -2.8973,
        -0.0175,
        -2.8973,
        -0.1,
    )
    upper_limit_rad: tuple[float, ...] = (
        2.8973,
        1.7628,
        2.8973,
        -0.0698,
        2.8973,
        3.7525,
        2.8973,
        1.0,
    )
    friction_smoothing_rad_s: float = 0.005
    limit_stiffness_nm_per_rad: float = 20.0
    limit_damping_nms_per_rad: float = 0.05
    #: Back-EMF damping while a voltage-output controller (modes 3/4/5) drives the motor.
    voltage_mode_damping_nms_per_rad: float = 0.01
    #: Internal integration step (s); ``step`` sub-steps to stay at or below it.
    dt_s: float = 1e-3

    def __post_init__(self) -> None:
        n = len(self.inertia_kg_m2)
        for name in (
            "damping_nms_per_rad",
            "coulomb_friction_nm",
            "lower_limit_rad",
            "upper_limit_rad",
        ):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} entries, inertia has {n}")
        if any(i <= 0 for i in self.inertia_kg_m2):
            raise ValueError("inertia_kg_m2 must be positive")
        if any(b < 0 for b in self.damping_nms_per_rad) or any(
            f < 0 for f in self.coulomb_friction_nm
        ):
            raise ValueError("damping and friction must be non-negative")
        if any(lo >= hi for lo, hi in zip(self.lower_limit_rad, self.upper_limit_rad, strict=True)):
            raise ValueError("every lower_limit_rad must be below its upper_limit_rad")
        if not 0 < self.dt_s <= 0.01:
            raise ValueError(f"dt_s must be in (0, 0.01], got {self.dt_s}")
        if self.friction_smoothing_rad_s <= 0:
            raise ValueError("friction_smoothing_rad_s must be positive")

    @property
    def n_joints(self) -> int:
        return len(self.inertia_kg_m2)


@dataclass
class DriveCommand:
    """What the servos' control tables ask of their motors; constant over one ``step``.

    All arrays have shape (n,). Angles are motor-shaft radians (``sign * (q + offset)``).
    """

    torque_on: np.ndarray  # bool
    mode: np.ndarray  # int, Operating Mode
    goal_current_a: np.ndarray
    current_limit_a: np.ndarray
    goal_shaft_rad: np.ndarray
    kp_a_per_rad: np.ndarray
    kd_a_per_rad_s: np.ndarray
    torque_constant_nm_per_a: np.ndarray
    sign: np.ndarray  # +1 / -1
    offset_rad: np.ndarray

    @classmethod
    def idle(cls, n: int) -> DriveCommand:
        zeros = np.zeros(n)
        return cls(
            torque_on=np.zeros(n, dtype=bool),
            mode=np.zeros(n, dtype=int),
            goal_current_a=zeros.copy(),
            current_limit_a=zeros.copy(),
            goal_shaft_rad=zeros.copy(),
            kp_a_per_rad=zeros.copy(),
            kd_a_per_rad_s=zeros.copy(),
            torque_constant_nm_per_a=np.ones(n),
            sign=np.ones(n),
            offset_rad=zeros.copy(),
        )


#: External torque source: (q_rad, dq_rad_s) -> torque (Nm), shape (n,).
ExternalTorque = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class LeaderPhysics:
    """State and integrator of the leader's joints."""

    config: LeaderPhysicsConfig = field(default_factory=LeaderPhysicsConfig)
    q_rad: np.ndarray = field(default=None)  # type: ignore[arg-type]  # None: zeros
    dq_rad_s: np.ndarray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        n = self.config.n_joints
        self.q_rad = np.zeros(n) if self.q_rad is None else np.array(self.q_rad, dtype=float)
        self.dq_rad_s = (
            np.zeros(n) if self.dq_rad_s is None else np.array(self.dq_rad_s, dtype=float)
        )
        if self.q_rad.shape != (n,) or self.dq_rad_s.shape != (n,):
            raise ValueError(f"q_rad and dq_rad_s must have shape ({n},)")
        c = self.config
        self._inertia = np.asarray(c.inertia_kg_m2, dtype=float)
        self._damping = np.asarray(c.damping_nms_per_rad, dtype=float)
        self._friction = np.asarray(c.coulomb_friction_nm, dtype=float)
        self._lower = np.asarray(c.lower_limit_rad, dtype=float)
        self._upper = np.asarray(c.upper_limit_rad, dtype=float)
        #: Motor current at the end of the last step (A), what Present Current reports.
        self.motor_current_a = np.zeros(n)
        #: Joint torque from the motors at the end of the last step (Nm).
        self.motor_torque_nm = np.zeros(n)

    def motor_current(self, drive: DriveCommand, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Current each motor draws for the joint state ``(q, dq)`` under ``drive`` (A)."""
        fixed, kp, kd, servo_limit = self._current_terms(drive)
        servo = kp * (drive.goal_shaft_rad - drive.sign * (q + drive.offset_rad)) - kd * (
            drive.sign * dq
        )
        return fixed + np.minimum(np.maximum(servo, -servo_limit), servo_limit)

    @staticmethod
    def _current_terms(
        drive: DriveCommand,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Split the motor model into a state-independent current and a clipped PD servo."""
        on = drive.torque_on
        mode = drive.mode
        limit = drive.current_limit_a
        current_mode = on & (mode == _MODE_CURRENT)
        position_mode = on & ((mode == _MODE_POSITION) | (mode == _MODE_EXTENDED_POSITION))
        current_based = on & (mode == _MODE_CURRENT_BASED_POSITION)
        fixed = np.where(
            current_mode, np.minimum(np.maximum(drive.goal_current_a, -limit), limit), 0.0
        )
        servo_limit = np.where(
            position_mode,
            limit,
            np.where(current_based, np.minimum(np.abs(drive.goal_current_a), limit), 0.0),
        )
        servo_on = position_mode | current_based
        return (
            fixed,
            np.where(servo_on, drive.kp_a_per_rad, 0.0),
            np.where(servo_on, drive.kd_a_per_rad_s, 0.0),
            servo_limit,
        )

    def step(
        self, dt_s: float, drive: DriveCommand, external: ExternalTorque | None = None
    ) -> None:
        """Advance by ``dt_s`` seconds in equal sub-steps no longer than ``config.dt_s``.

        Written for speed (the pty responder runs it on every request): everything that
        does not depend on the state is hoisted out of the sub-step loop, and the loop
        uses only cheap ufuncs on (n,) arrays.
        """
        if dt_s <= 0:
            return
        c = self.config
        n_sub = max(1, math.ceil(dt_s / c.dt_s - 1e-9))
        h = dt_s / n_sub
        inv_i_h = h / self._inertia
        inv_eps = 1.0 / c.friction_smoothing_rad_s
        kt_sign = drive.sign * drive.torque_constant_nm_per_a
        fixed, kp, kd, servo_limit = self._current_terms(drive)
        servo_active = bool(np.any(servo_limit > 0))
        neg_servo_limit = -servo_limit
        # Back-EMF damps the joint while the position controller (a voltage output) drives it.
        base_damping = self._damping + np.where(
            servo_limit > 0, c.voltage_mode_damping_nms_per_rad, 0.0
        )
        friction_gain = self._friction * inv_eps
        k_limit, c_limit = c.limit_stiffness_nm_per_rad, c.limit_damping_nms_per_rad
        lower, upper = self._lower, self._upper
        sign = drive.sign
        goal_q = drive.sign * drive.goal_shaft_rad - drive.offset_rad  # goal in joint coordinates
        kp_joint, kd_joint = kp, kd  # sign^2 = 1: the servo law is the same in joint coordinates
        q, dq = self.q_rad, self.dq_rad_s
        current = fixed
        for _ in range(n_sub):
            if servo_active:
                servo = sign * (kp_joint * (goal_q - q) - kd_joint * dq)
                current = fixed + np.minimum(np.maximum(servo, neg_servo_limit), servo_limit)
            tau = kt_sign * current
            if external is not None:
                tau = tau + external(q, dq)
            violation = q - np.minimum(np.maximum(q, lower), upper)
            # Inside the stops (the usual case) the limit spring and damper add exact
            # zeros, so they are skipped: same numbers, five ufuncs fewer per sub-step.
            at_limit = violation.any()
            if at_limit:
                tau = tau - k_limit * violation
            # Smoothed Coulomb friction F tanh(w/eps) as an implicit secant damping
            # F tanh(w/eps)/w (even in w); at w = 0 it tends to F/eps, which the +tiny keeps.
            x = np.abs(dq) * inv_eps + 1e-12
            damping = base_damping + friction_gain * (np.tanh(x) / x)
            if at_limit:
                damping = damping + c_limit * (violation != 0.0)
            dq = (dq + inv_i_h * tau) / (1.0 + inv_i_h * damping)
            q = q + h * dq
        self.q_rad, self.dq_rad_s = q, dq
        self.motor_current_a = current
        self.motor_torque_nm = kt_sign * current
