"""Control tables <-> leader physics: what the motors are told, what the host reads back.

Each step, :meth:`RegisterBridge.drive_command` turns the goal registers (Operating Mode,
Goal Current, Goal Position, gains, limits, Torque Enable) into the motor model's inputs,
and :meth:`RegisterBridge.write_present` turns the arm's state into Present Position,
Velocity, Current, PWM, Moving and Realtime Tick, packed into every servo's memory. The
drive command is cached until something may have written a control table
(:meth:`invalidate`): rebuilding it reads eight tables, which would dominate a 1 kHz step.
The host writes Goal Current (or Goal Position) every tick, so a write that touches only
those refreshes just them in the cached command (8 registers instead of 80).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.sim.emulated_servo import EmulatedServo
from gelloforce.sim.leader_physics import DriveCommand, LeaderPhysics

#: Full-scale output of the X-series position controller (PWM Limit default).
PWM_FULL_SCALE = 885.0

_FORMATS = {
    (1, True): "<b",
    (1, False): "<B",
    (2, True): "<h",
    (2, False): "<H",
    (4, True): "<i",
    (4, False): "<I",
}
#: Goal registers a host writes every tick (see :meth:`RegisterBridge.invalidate`).
_PER_TICK_GOALS = (Reg.GOAL_CURRENT, Reg.GOAL_POSITION)
#: The registers written back every step, with their signedness.
_PRESENT = (
    (Reg.PRESENT_POSITION, True),
    (Reg.PRESENT_VELOCITY, True),
    (Reg.PRESENT_CURRENT, True),
    (Reg.PRESENT_PWM, True),
    (Reg.MOVING, False),
    ("Realtime Tick", False),
)


@dataclass(frozen=True, slots=True)
class ServoConstants:
    """Per-servo numbers needed every step, resolved once from the control table."""

    kt_nm_per_a: float
    current_unit_a: float
    counts_per_rad: float
    velocity_unit_rad_s: float
    present_layout: tuple[tuple[str, int, str], ...]  # (struct format, address, register)

    @classmethod
    def of(cls, servo: EmulatedServo) -> ServoConstants:
        table = servo.table
        layout = [
            (_FORMATS[(table[name].size, signed)], table[name].address, str(name))
            for name, signed in _PRESENT
            if name in table
        ]
        return cls(
            kt_nm_per_a=servo.spec.torque_constant_nm_per_a,
            current_unit_a=servo.spec.current_unit_ma / 1000.0,
            counts_per_rad=table.counts_per_rev / (2 * math.pi),
            velocity_unit_rad_s=table.velocity_unit_rad_s,
            present_layout=tuple(layout),
        )


class RegisterBridge:
    """The servos' control tables on one side, the leader's physics on the other."""

    def __init__(
        self,
        servos: list[EmulatedServo],
        signs: np.ndarray,
        offsets_rad: np.ndarray,
        zero_count: int,
    ) -> None:
        self.servos = servos
        self.constants = [ServoConstants.of(s) for s in servos]
        self.sign = signs
        self.offset_rad = offsets_rad
        self.zero_count = zero_count
        self._drive: DriveCommand | None = None
        self._goals_stale = False
        #: Address ranges that hold a per-tick goal register in every servo's table.
        spans = [
            {
                (s.table[name].address, s.table[name].address + s.table[name].size)
                for name in _PER_TICK_GOALS
                if name in s.table
            }
            for s in servos
        ]
        self._goal_spans: frozenset[tuple[int, int]] = (
            frozenset(set.intersection(*spans)) if spans else frozenset()
        )
        self._present_params: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.zeros(0),) * 3
        self._counts_per_rad = np.array([k.counts_per_rad for k in self.constants])
        self._velocity_unit = np.array([k.velocity_unit_rad_s for k in self.constants])
        self._current_unit = np.array([k.current_unit_a for k in self.constants])

    def invalidate(self, address: int | None = None, length: int = 0) -> None:
        """A control table may have changed: rebuild the drive command at the next use.

        With ``address``/``length`` inside one per-tick goal register (Goal Current,
        Goal Position), only the goals are re-read at the next use.
        """
        within_goal = address is not None and any(
            start <= address and address + length <= end for start, end in self._goal_spans
        )
        if within_goal and self._drive is not None:
            self._goals_stale = True
        else:
            self._drive = None

    def drive_command(self) -> DriveCommand:
        """Motor inputs from the control tables (cached until :meth:`invalidate`)."""
        if self._drive is not None:
            if self._goals_stale:
                self._refresh_goals(self._drive)
            return self._drive
        self._goals_stale = False
        n = len(self.servos)
        drive = DriveCommand.idle(n)
        drive.sign = self.sign
        drive.offset_rad = self.offset_rad
        homing = np.zeros(n)
        limit_raw = np.ones(n)
        moving_threshold = np.zeros(n)
        for i, (servo, k) in enumerate(zip(self.servos, self.constants, strict=True)):
            homing[i] = servo.get(Reg.HOMING_OFFSET)
            limit_raw[i] = max(1, servo.get(Reg.CURRENT_LIMIT))
            moving_threshold[i] = servo.get("Moving Threshold")
            drive.torque_constant_nm_per_a[i] = k.kt_nm_per_a
            drive.torque_on[i] = servo.torque_enabled and not servo.watchdog_error
            limit_a = servo.get(Reg.CURRENT_LIMIT) * k.current_unit_a
            drive.mode[i] = servo.get(Reg.OPERATING_MODE)
            drive.current_limit_a[i] = limit_a
            drive.goal_current_a[i] = servo.get(Reg.GOAL_CURRENT) * k.current_unit_a
            goal_counts = servo.get(Reg.GOAL_POSITION) - homing[i] - self.zero_count
            drive.goal_shaft_rad[i] = goal_counts / k.counts_per_rad
            # Position controller output, full scale (885) mapped to the Current Limit.
            amps_per_count = limit_a / PWM_FULL_SCALE
            drive.kp_a_per_rad[i] = (
                servo.get(Reg.POSITION_P_GAIN) / 128.0 * k.counts_per_rad * amps_per_count
            )
            drive.kd_a_per_rad_s[i] = (
                servo.get(Reg.POSITION_D_GAIN) / 16.0 * k.counts_per_rad * 1e-3 * amps_per_count
            )
        self._present_params = (homing, limit_raw, moving_threshold)
        self._drive = drive
        return drive

    def _refresh_goals(self, drive: DriveCommand) -> None:
        """Re-read Goal Current and Goal Position into the cached ``drive``."""
        homing = self._present_params[0]
        for i, (servo, k) in enumerate(zip(self.servos, self.constants, strict=True)):
            drive.goal_current_a[i] = servo.get(Reg.GOAL_CURRENT) * k.current_unit_a
            goal_counts = servo.get(Reg.GOAL_POSITION) - homing[i] - self.zero_count
            drive.goal_shaft_rad[i] = goal_counts / k.counts_per_rad
        self._goals_stale = False

    def write_present(self, physics: LeaderPhysics, time_s: float) -> None:
        """Pack the arm's state into every servo's Present * registers."""
        self.drive_command()  # make sure the per-servo register parameters are current
        homing, limit_raw, moving_threshold = self._present_params
        shaft = self.sign * (physics.q_rad + self.offset_rad)
        position = np.rint(self.zero_count + shaft * self._counts_per_rad) + homing
        velocity = np.rint(self.sign * physics.dq_rad_s / self._velocity_unit)
        current = np.rint(physics.motor_current_a / self._current_unit)
        pwm = np.rint(PWM_FULL_SCALE * np.minimum(np.maximum(current / limit_raw, -1.0), 1.0))
        moving = np.abs(velocity) > moving_threshold
        tick = int(time_s * 1000) % 32768
        columns = {
            Reg.PRESENT_POSITION: np.minimum(np.maximum(position, -(2**31)), 2**31 - 1)
            .astype(int)
            .tolist(),
            Reg.PRESENT_VELOCITY: np.minimum(np.maximum(velocity, -(2**31)), 2**31 - 1)
            .astype(int)
            .tolist(),
            Reg.PRESENT_CURRENT: np.minimum(np.maximum(current, -(2**15)), 2**15 - 1)
            .astype(int)
            .tolist(),
            Reg.PRESENT_PWM: pwm.astype(int).tolist(),
            Reg.MOVING: moving.astype(int).tolist(),
            "Realtime Tick": [tick] * len(self.servos),
        }
        for i, (servo, k) in enumerate(zip(self.servos, self.constants, strict=True)):
            memory = servo.memory
            for fmt, address, name in k.present_layout:
                struct.pack_into(fmt, memory, address, columns[name][i])
