"""The virtual GELLO itself: eight emulated servos, their bus, and the arm they move."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gelloforce.control.dynamixel.constants import BAUD_RATE_VALUE, HardwareError
from gelloforce.sim.emulated_servo import EmulatedServo
from gelloforce.sim.leader_dynamics import RigidBodyLeaderPhysics
from gelloforce.sim.leader_physics import LeaderPhysics
from gelloforce.sim.operator_hand import N_ARM_JOINTS, OperatorHand
from gelloforce.sim.virtual_gello.config import VirtualGelloConfig
from gelloforce.sim.virtual_gello.faults import FaultKind, FaultSpec, ServoFaults
from gelloforce.sim.virtual_gello.protocol import ServoBus
from gelloforce.sim.virtual_gello.registers import RegisterBridge


class VirtualGello(ServoBus):
    """An emulated 8-servo GELLO (see the package docstring)."""

    def __init__(self, config: VirtualGelloConfig | None = None) -> None:
        self.config = config or VirtualGelloConfig()
        c = self.config
        baud_value = BAUD_RATE_VALUE[c.baud_rate_bps]
        servos = [
            EmulatedServo(
                sid, model, baud_rate_value=baud_value, return_delay_value=c.return_delay_value
            )
            for sid, model in zip(c.servo_ids, c.model_numbers, strict=True)
        ]
        super().__init__(servos, c.seed)
        self.registers = RegisterBridge(
            servos,
            signs=np.asarray(c.joint_signs, dtype=float),
            offsets_rad=np.asarray(c.joint_offsets_rad, dtype=float),
            zero_count=c.zero_count,
        )
        q0 = np.asarray(c.initial_q_rad, dtype=float)
        self.physics: LeaderPhysics = (
            LeaderPhysics(c.physics, q_rad=q0)
            if c.rigid_body is None
            else RigidBodyLeaderPhysics(c.rigid_body, c.physics, q_rad=q0)
        )
        arm_q = np.asarray(c.initial_q_rad[:N_ARM_JOINTS])
        hand_cfg = c.hand
        gripper0 = (c.initial_q_rad[-1] - hand_cfg.gripper_open_rad) / (
            hand_cfg.gripper_closed_rad - hand_cfg.gripper_open_rad
        )
        self.hand = OperatorHand(hand_cfg, arm_q, float(min(1.0, max(0.0, gripper0))))
        self.registers.write_present(self.physics, self.time_s)
        self._fault_handlers: dict[FaultKind, Callable[[FaultSpec], None]] = {
            FaultKind.DROP_REPLIES: lambda f: self.drop_replies(f.servo_id, f.count, f.probability),
            FaultKind.CORRUPT_CRC: lambda f: self.corrupt_crc(f.servo_id, f.count, f.probability),
            FaultKind.SILENCE: lambda f: self.silence(f.servo_id),
            FaultKind.UNSILENCE: lambda f: self.unsilence(f.servo_id),
            FaultKind.BROWN_OUT: lambda f: self.brown_out(f.servo_id),
        }

    # ------------------------------------------------------------------ public state
    def servo(self, servo_id: int) -> EmulatedServo:
        """The servo currently answering to ``servo_id``."""
        try:
            return self.servos[self._by_id[servo_id]]
        except KeyError:
            raise KeyError(
                f"no servo with ID {servo_id} in the chain {sorted(self._by_id)}"
            ) from None

    def true_joint_positions(self) -> np.ndarray:
        """Ground-truth arm joint angles q_true (7,), rad, before the planted calibration."""
        return self.physics.q_rad[:N_ARM_JOINTS].copy()

    def true_gripper_fraction(self) -> float:
        """Trigger position mapped to 0 (open) .. 1 (closed), unclipped."""
        h = self.hand.config
        return float(
            (self.physics.q_rad[-1] - h.gripper_open_rad)
            / (h.gripper_closed_rad - h.gripper_open_rad)
        )

    def motor_torques_nm(self) -> np.ndarray:
        """Joint torque the motors applied at the end of the last step (8,), Nm."""
        return self.physics.motor_torque_nm.copy()

    # ------------------------------------------------------------------ simulation
    def step(self, dt_s: float) -> None:
        """Advance the arm by ``dt_s`` seconds and refresh every Present * register."""
        if not dt_s >= 0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be a finite non-negative number, got {dt_s}")
        with self.lock:
            if dt_s > 0:
                self.physics.step(dt_s, self.registers.drive_command(), self.hand)
                self.time_s += dt_s
            for servo in self.servos:
                if not servo.watchdog_error:
                    servo.update_watchdog(self.time_s)
                    if servo.watchdog_error:
                        self.registers.invalidate()
            self.registers.write_present(self.physics, self.time_s)

    def _tables_written(self, address: int | None = None, length: int = 0) -> None:
        self.registers.invalidate(address, length)

    def _servos_reset(self) -> None:
        self.registers.write_present(self.physics, self.time_s)

    # ------------------------------------------------------------------ faults
    def _fault(self, servo_id: int) -> ServoFaults:
        for servo, fault in zip(self.servos, self._faults, strict=True):
            if servo.servo_id == servo_id:
                return fault
        raise KeyError(f"no servo with ID {servo_id} in the chain")

    def inject(self, fault: FaultSpec) -> None:
        """Apply a :class:`FaultSpec` (the declarative form of the methods below)."""
        self._fault_handlers[fault.kind](fault)

    def drop_replies(
        self, servo_id: int, count: int | None = None, probability: float | None = None
    ) -> None:
        """Lose the next ``count`` replies of a servo, or each with ``probability``.

        The servo still executes the instruction; only its status packet never arrives.
        """
        spec = FaultSpec(FaultKind.DROP_REPLIES, servo_id, count, probability)
        with self.lock:
            self._fault(servo_id).drop(spec.count, spec.probability)

    def corrupt_crc(
        self, servo_id: int, count: int | None = None, probability: float | None = None
    ) -> None:
        """Flip the CRC of the next ``count`` replies (default 1), or each with ``probability``."""
        spec = FaultSpec(FaultKind.CORRUPT_CRC, servo_id, count, probability)
        with self.lock:
            self._fault(servo_id).corrupt(spec.count, spec.probability)

    def silence(self, servo_id: int) -> None:
        """The servo drops off the bus (a loose cable): it neither hears nor answers."""
        with self.lock:
            self._fault(servo_id).silenced = True

    def unsilence(self, servo_id: int) -> None:
        with self.lock:
            self._fault(servo_id).silenced = False

    def brown_out(self, servo_id: int) -> None:
        """Supply dip: Input Voltage error latched, torque off, Alert in every status, until REBOOT."""
        with self.lock:
            self.servo(servo_id).raise_hardware_error(
                HardwareError.INPUT_VOLTAGE, force_torque_off=True
            )
            self.registers.invalidate()

    def clear_faults(self, servo_id: int | None = None) -> None:
        """Remove injected communication faults (not latched hardware errors: REBOOT those)."""
        with self.lock:
            for servo, fault in zip(self.servos, self._faults, strict=True):
                if servo_id is None or servo.servo_id == servo_id:
                    fault.reset()
