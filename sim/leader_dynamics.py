"""Coupled rigid-body dynamics of the virtual GELLO's arm: gravity, link masses, stiction.

:class:`~gelloforce.sim.leader_physics.LeaderPhysics` treats each servo as its own axis
without gravity, which is enough for the driver and the feedback laws but cannot show a
leader sag when the hand lets go. :class:`RigidBodyLeaderPhysics` keeps its motor model,
stops and trigger axis, and replaces the seven arm axes by the leader's rigid-body model
(``control/leader_model.py``, Pinocchio):

    M(q) q'' + C(q, q') q' + g(q) = tau_motor + tau_hand - tau_friction + tau_stop

Servo friction is static (breakaway) and viscous with a Stribeck drop in between:
``f(w) = (F_c + (F_s - F_c) exp(-(w/v_s)^2)) tanh(w/eps) + b w``. Like the base model it is
integrated as an implicit secant damping (``f(w)/w`` on the diagonal of ``M + h D``), so a
joint held below breakaway stays put (it creeps at about ``eps`` rad/s) and one pushed past
it breaks away, without the chatter an explicit stick-slip switch would have at 1 ms.

The virtual GELLO's *true* arm may differ from the model the controller uses: plant other
masses with ``LeaderDynamicsConfig(estimate=...)`` and identification has work to do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gelloforce.control.leader_model import N_LINKS, LeaderInertialEstimate, LeaderModel
from gelloforce.sim.leader_physics import (
    DriveCommand,
    ExternalTorque,
    LeaderPhysics,
    LeaderPhysicsConfig,
)


@dataclass(frozen=True)
class LeaderDynamicsConfig:
    """The arm's true masses and servo friction (7 arm joints; the trigger stays 1-D)."""

    estimate: LeaderInertialEstimate = field(default_factory=LeaderInertialEstimate)
    #: Breakaway torque of each backdriven XL330 (Nm).
    static_friction_nm: tuple[float, ...] = (0.02,) * N_LINKS
    #: Sliding (Coulomb) friction once moving (Nm), <= static.
    coulomb_friction_nm: tuple[float, ...] = (0.012,) * N_LINKS
    #: Viscous friction of the gearbox (Nm s/rad).
    viscous_nms_per_rad: tuple[float, ...] = (2e-3,) * N_LINKS
    #: Speed over which friction falls from static to Coulomb (rad/s).
    stribeck_speed_rad_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("static_friction_nm", "coulomb_friction_nm", "viscous_nms_per_rad"):
            values = getattr(self, name)
            if len(values) != N_LINKS or any(v < 0 or not math.isfinite(v) for v in values):
                raise ValueError(f"{name} needs {N_LINKS} finite values >= 0")
        if any(
            c > s for c, s in zip(self.coulomb_friction_nm, self.static_friction_nm, strict=True)
        ):
            raise ValueError("coulomb_friction_nm must not exceed static_friction_nm")
        if self.stribeck_speed_rad_s <= 0:
            raise ValueError("stribeck_speed_rad_s must be > 0")


class RigidBodyLeaderPhysics(LeaderPhysics):
    """:class:`LeaderPhysics` whose arm joints are one coupled rigid body under gravity."""

    def __init__(
        self,
        dynamics: LeaderDynamicsConfig | None = None,
        config: LeaderPhysicsConfig | None = None,
        q_rad: np.ndarray | None = None,
    ) -> None:
        config = config or LeaderPhysicsConfig()
        super().__init__(config, q_rad=np.zeros(config.n_joints) if q_rad is None else q_rad)
        if self.config.n_joints != N_LINKS + 1:
            raise ValueError(f"the rigid-body leader has {N_LINKS} arm joints and a trigger")
        self.dynamics = dynamics or LeaderDynamicsConfig()
        self.model = LeaderModel(self.dynamics.estimate)
        d = self.dynamics
        self._fs = np.asarray(d.static_friction_nm, dtype=float)
        self._fc = np.asarray(d.coulomb_friction_nm, dtype=float)
        self._visc = np.asarray(d.viscous_nms_per_rad, dtype=float)

    def true_gravity_nm(self, q_arm_rad: np.ndarray | None = None) -> np.ndarray:
        """g(q) (7,) of the true arm (default: at its present pose)."""
        return self.model.gravity(self.q_rad[:N_LINKS] if q_arm_rad is None else q_arm_rad)

    def _friction_damping(self, dq: np.ndarray, inv_eps: float) -> np.ndarray:
        """Secant damping f(w)/w (Nm s/rad) of the arm joints' friction at speed ``dq``."""
        w = dq[:N_LINKS]
        level = self._fc + (self._fs - self._fc) * np.exp(
            -((w / self.dynamics.stribeck_speed_rad_s) ** 2)
        )
        x = np.abs(w) * inv_eps + 1e-12
        return self._visc + level * inv_eps * (np.tanh(x) / x)

    def step(
        self, dt_s: float, drive: DriveCommand, external: ExternalTorque | None = None
    ) -> None:
        """Advance ``dt_s`` in sub-steps of at most ``config.dt_s`` (semi-implicit Euler).

        The arm's velocity update solves ``(M + h D) dq+ = M dq + h (tau - C dq - g)`` with
        ``D`` every dissipative term (friction secant, back-EMF, stop damping); the trigger
        axis is the base model's.
        """
        if dt_s <= 0:
            return
        c = self.config
        n_sub = max(1, math.ceil(dt_s / c.dt_s - 1e-9))
        h = dt_s / n_sub
        inv_eps = 1.0 / c.friction_smoothing_rad_s
        kt_sign = drive.sign * drive.torque_constant_nm_per_a
        fixed, kp, kd, servo_limit = self._current_terms(drive)
        servo_active = bool(np.any(servo_limit > 0))
        base_damping = np.where(servo_limit > 0, c.voltage_mode_damping_nms_per_rad, 0.0)
        trig = N_LINKS  # index of the trigger axis
        trigger_damping = self._damping[trig]
        trigger_friction_gain = self._friction[trig] * inv_eps
        k_limit, c_limit = c.limit_stiffness_nm_per_rad, c.limit_damping_nms_per_rad
        goal_q = drive.sign * drive.goal_shaft_rad - drive.offset_rad
        q, dq = self.q_rad.copy(), self.dq_rad_s.copy()
        current = fixed
        model = self.model
        arm = slice(0, N_LINKS)
        for _ in range(n_sub):
            if servo_active:
                servo = drive.sign * (kp * (goal_q - q) - kd * dq)
                current = fixed + np.clip(servo, -servo_limit, servo_limit)
            tau = kt_sign * current
            if external is not None:
                tau = tau + external(q, dq)
            violation = q - np.clip(q, self._lower, self._upper)
            tau = tau - k_limit * violation
            damping = base_damping + c_limit * (violation != 0.0)
            # Arm: coupled rigid body.
            mass = model.mass_matrix(q[arm])
            nle = model.nonlinear_effects(q[arm], dq[arm])
            d_arm = damping[arm] + self._friction_damping(dq, inv_eps)
            lhs = mass + h * np.diag(d_arm)
            rhs = mass @ dq[arm] + h * (tau[arm] - nle)
            dq[arm] = np.linalg.solve(lhs, rhs)
            # Trigger: the base model's single axis.
            x = abs(dq[trig]) * inv_eps + 1e-12
            d_trig = damping[trig] + trigger_damping + trigger_friction_gain * (math.tanh(x) / x)
            inv_i_h = h / self._inertia[trig]
            dq[trig] = (dq[trig] + inv_i_h * tau[trig]) / (1.0 + inv_i_h * d_trig)
            q = q + h * dq
        self.q_rad, self.dq_rad_s = q, dq
        self.motor_current_a = current
        self.motor_torque_nm = kt_sign * current
