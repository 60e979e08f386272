"""The GELLO leader arm: calibrated joint angles in, joint torques out, over Dynamixel.

One control tick costs the bus exactly one SYNC_READ (Present Current/Velocity/Position,
the contiguous block 126..135, all servos) and one SYNC_WRITE (Goal Current), which is
what makes 500 Hz+ possible at 4 Mbps. Joints run in current mode (Operating Mode 0) so
the arm is backdrivable in free motion and the force-feedback torque is the only torque
the operator feels; with the Bus Watchdog armed, a dead host leaves no current applied.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.constants import OperatingMode
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.dynamixel.errors import DynamixelError, HardwareAlertError
from gelloforce.control.dynamixel.servo_specs import servo_spec


class LeaderUnavailable(RuntimeError):
    """A leader without a bus (a policy in the leader's place) has no reading for this
    tick. The loop counts it as it counts a failed bus read: the follower holds once the
    bus watchdog trips, and nothing is commanded from a stale reading."""


@dataclass(frozen=True, slots=True)
class LeaderState:
    """One reading of the leader."""

    q_rad: np.ndarray  # (7,) follower-frame joint angles
    dq_rad_s: np.ndarray  # (7,)
    gripper: float  # 0 released .. 1 squeezed
    current_ma: np.ndarray  # (8,) present current per servo (joints then gripper), servo frame
    time_s: float


class Leader(Protocol):
    """What the teleoperation loop needs from any leader device."""

    dof: int

    def connect(self) -> None: ...
    def read(self) -> LeaderState: ...
    def command_torque(self, tau_nm: np.ndarray) -> np.ndarray: ...
    def max_torque_nm(self) -> np.ndarray:
        """(dof,) the largest joint torque ``command_torque`` may apply: the loop's
        saturation of the feedback (zeros for a leader with no actuators)."""
        ...

    def zero_torque(self) -> None: ...
    def disconnect(self) -> None: ...


@dataclass(frozen=True)
class CurrentUnits:
    """Joint torque <-> Goal Current for one GELLO: signs, torque constants, the servos'
    current unit and the clipped current limit (mA), all fixed once it is connected.

    A value, so that it can cross to a process that does not own the bus (JSON)."""

    signs: np.ndarray  # (7,) +1/-1 per joint
    kt_nm_per_a: np.ndarray  # (7,) torque constant per joint servo
    unit_ma: np.ndarray  # (n,) mA per Goal Current unit, every servo
    limit_ma: np.ndarray  # (n,) the current limit times the configured fraction

    @property
    def dof(self) -> int:
        return len(self.signs)

    def torque_to_current_ma(self, tau_nm: np.ndarray) -> np.ndarray:
        """Joint torque (7,) -> signed goal current per joint servo (mA), clipped."""
        n = self.dof
        current_ma = 1000.0 * self.signs * np.asarray(tau_nm, dtype=float) / self.kt_nm_per_a
        limit = self.limit_ma[:n]
        return np.minimum(np.maximum(current_ma, -limit), limit)  # np.clip: 2x slower

    def goal_current_raw(self, tau_nm: np.ndarray) -> np.ndarray:
        """Joint torques (7,) -> Goal Current register values of all servos (int)."""
        current_ma = np.zeros(len(self.unit_ma))
        current_ma[: self.dof] = self.torque_to_current_ma(tau_nm)
        return np.rint(current_ma / self.unit_ma).astype(int)

    def goal_current_ma(self, raw: np.ndarray) -> np.ndarray:
        """Goal Current register values -> mA (what the servos are told)."""
        return np.asarray(raw) * self.unit_ma

    def max_torque_nm(self) -> np.ndarray:
        """Largest joint torque the leader may apply (after the current-limit margin)."""
        return self.limit_ma[: self.dof] * self.kt_nm_per_a / 1000.0

    def to_json(self) -> dict[str, list[float]]:
        return {name: getattr(self, name).tolist() for name in _UNIT_FIELDS}

    @classmethod
    def from_json(cls, raw: dict[str, list[float]]) -> CurrentUnits:
        return cls(**{name: np.asarray(raw[name], dtype=float) for name in _UNIT_FIELDS})


_UNIT_FIELDS = ("signs", "kt_nm_per_a", "unit_ma", "limit_ma")


@dataclass
class LeaderConfig:
    """Settings of the leader driver."""

    #: Bus Watchdog timeout; the servos drop their goal current if the host goes quiet.
    bus_watchdog_ms: int = 100
    #: Commanded current is clipped to this fraction of each servo's Current Limit.
    current_limit_fraction: float = 0.8
    #: Reboot servos whose Alert flag is raised during connect().
    reboot_on_alert: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.current_limit_fraction <= 1.0:
            raise ValueError("current_limit_fraction must be in (0, 1]")
        if not 0 <= self.bus_watchdog_ms <= 127 * 20:
            raise ValueError("bus_watchdog_ms must be in [0, 2540]")


class GelloLeader:
    """A GELLO arm on a :class:`DynamixelBus`."""

    dof = 7

    def __init__(
        self,
        bus: DynamixelBus,
        calibration: GelloCalibration,
        config: LeaderConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus = bus
        self.calibration = calibration
        self.config = config or LeaderConfig()
        self._clock = clock
        self.ids = calibration.all_ids
        self.models: dict[int, int] = {}
        self._kt = np.ones(self.dof)
        self._unit_ma = np.ones(len(self.ids))
        self._limit_ma = np.zeros(len(self.ids))
        self._vel_unit = np.ones(len(self.ids))
        self._counts_per_rad = np.ones(len(self.ids))
        self._zero_count = np.zeros(len(self.ids))
        self.connected = False
        self._units: CurrentUnits | None = None
        self._units_key: tuple[int, GelloCalibration | None] = (0, None)
        self._units_generation = 0  # bumped whenever _load_units reads the servos again

    @property
    def _signs(self) -> np.ndarray:
        return np.asarray(self.calibration.joint_signs, dtype=float)

    # -- lifecycle -------------------------------------------------------------------
    def connect(self) -> None:
        """Find every servo, put joints in current mode with zero current, torque on."""
        missing = []
        for servo_id in self.ids:
            try:
                self.models[servo_id] = self.bus.ping(servo_id)
            except DynamixelError:
                missing.append(servo_id)
        if missing:
            raise DynamixelError(
                None,
                "connect",
                f"servo(s) {missing} did not answer; check power, cabling and baud rate",
            )
        for servo_id in self.ids:
            try:
                status = self.bus.read(servo_id, Reg.HARDWARE_ERROR_STATUS)
            except HardwareAlertError as exc:
                status = exc.hardware_status or 1
            if status:
                if not self.config.reboot_on_alert:
                    raise HardwareAlertError(servo_id, status)
                # A brown-out or overload latches torque off until the servo reboots.
                self.bus.reboot(servo_id)
        self._load_units()
        self.bus.set_torque(self.ids, False)
        self.bus.set_operating_mode(self.ids, OperatingMode.CURRENT)
        self.bus.set_bus_watchdog(self.ids, self.config.bus_watchdog_ms)
        self.bus.sync_write(Reg.GOAL_CURRENT, {i: 0 for i in self.ids})
        self.bus.set_torque(self.ids, True)
        self.connected = True

    def _load_units(self) -> None:
        self._units_generation += 1
        for k, servo_id in enumerate(self.ids):
            table = self.bus.table(servo_id)
            spec = servo_spec(self.models[servo_id])
            self._unit_ma[k] = spec.current_unit_ma
            limit_raw = self.bus.read(servo_id, Reg.CURRENT_LIMIT)
            self._limit_ma[k] = (
                limit_raw * spec.current_unit_ma * self.config.current_limit_fraction
            )
            self._vel_unit[k] = table.velocity_unit_rad_s
            self._counts_per_rad[k] = table.counts_per_rev / (2 * math.pi)
            self._zero_count[k] = table.zero_position_count
            if k < self.dof:
                override = self.calibration.torque_constants_nm_per_a
                self._kt[k] = override[k] if override else spec.torque_constant_nm_per_a

    def disconnect(self) -> None:
        """Zero current and torque off; leaves the arm limp and safe to handle."""
        if not self.connected:
            return
        try:
            self.zero_torque()
            self.bus.set_torque(self.ids, False)
            self.bus.set_bus_watchdog(self.ids, 0)
        finally:
            self.connected = False

    # -- per tick --------------------------------------------------------------------
    def read_servo_angles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw servo angles (rad from each servo's zero), velocities, currents (mA)."""
        state = self.bus.read_state(self.ids)
        theta = (state.position_raw - self._zero_count) / self._counts_per_rad
        omega = state.velocity_raw * self._vel_unit
        current_ma = state.current_raw * self._unit_ma
        return theta, omega, current_ma

    def read(self) -> LeaderState:
        theta, omega, current_ma = self.read_servo_angles()
        q = self.calibration.joint_angles(theta[: self.dof])
        return LeaderState(
            q_rad=q,
            dq_rad_s=self._signs * omega[: self.dof],
            gripper=self.calibration.gripper_fraction(float(theta[self.dof])),
            current_ma=current_ma,
            time_s=self._clock(),
        )

    def current_units(self) -> CurrentUnits:
        """The conversions between joint torque and Goal Current, as the servos gave them
        at connect (with today's joint signs): what a process that does not own the bus
        needs to compute the same goal currents (``control/leader_process.py``)."""
        # Built once per connect and calibration (each tick asks twice).
        if (
            self._units is None
            or self._units_key[0] != self._units_generation
            or self._units_key[1] is not self.calibration
        ):
            self._units = CurrentUnits(
                signs=self._signs,
                kt_nm_per_a=self._kt.copy(),
                unit_ma=self._unit_ma.copy(),
                limit_ma=self._limit_ma.copy(),
            )
            self._units_key = (self._units_generation, self.calibration)
        return self._units

    def torque_to_current_ma(self, tau_nm: np.ndarray) -> np.ndarray:
        """Joint torque (7,) -> signed goal current per joint servo (mA), clipped."""
        return self.current_units().torque_to_current_ma(tau_nm)

    def current_to_torque_nm(self, current_ma: np.ndarray) -> np.ndarray:
        return self._signs * np.asarray(current_ma[: self.dof], dtype=float) * self._kt / 1000.0

    def max_torque_nm(self) -> np.ndarray:
        """Largest joint torque the leader may apply (after the current-limit margin)."""
        return self.current_units().max_torque_nm()

    def command_torque(self, tau_nm: np.ndarray) -> np.ndarray:
        """Apply joint torques; returns the goal currents actually sent (mA, 8 servos)."""
        raw = self.goal_current_raw(tau_nm)
        self.write_goal_current_raw(raw)
        return raw * self._unit_ma

    def goal_current_raw(self, tau_nm: np.ndarray) -> np.ndarray:
        """Joint torques (7,) -> Goal Current register values of all servos (int, 8)."""
        return self.current_units().goal_current_raw(tau_nm)

    def goal_current_ma(self, raw: np.ndarray) -> np.ndarray:
        """Goal Current register values -> mA (what the servos are told)."""
        return np.asarray(raw) * self._unit_ma

    def write_goal_current_raw(self, raw: np.ndarray) -> None:
        """One SYNC_WRITE of Goal Current (register values, one per servo in ``ids``)."""
        self.bus.sync_write(Reg.GOAL_CURRENT, dict(zip(self.ids, raw.tolist(), strict=True)))

    def zero_torque(self) -> None:
        self.bus.sync_write(Reg.GOAL_CURRENT, {i: 0 for i in self.ids})

    # -- issue 17: position goals, for the dynamics identification that holds poses ------
    def joint_goal_counts(self, q_rad: np.ndarray) -> dict[int, int]:
        """Goal Position (raw counts) per joint servo that puts the joints at ``q_rad`` (7,)."""
        offsets = np.asarray(self.calibration.joint_offsets_rad, dtype=float)
        theta = self._signs * (np.asarray(q_rad, dtype=float) + offsets)
        counts = self._zero_count[: self.dof] + theta * self._counts_per_rad[: self.dof]
        return dict(zip(self.ids[: self.dof], np.rint(counts).astype(int).tolist(), strict=True))
