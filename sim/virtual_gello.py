"""The virtual GELLO: a chain of emulated Dynamixels over simulated leader-arm physics.

``VirtualGello`` answers Protocol 2.0 instruction packets the way a bus of X-series servos
does (PING, READ, WRITE, REG_WRITE/ACTION, FACTORY_RESET, REBOOT, SYNC_READ,
FAST_SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE), and ``step`` advances the arm behind
them: the motors act on the joints according to what the host wrote into the control
tables, the simulated operator hand pulls on them, and Present Position / Velocity /
Current are written back for the host to read. Transports (``sim.transports``) carry the
bytes: a pty for the unmodified SDK in another thread or process, or an in-process port.

Nothing here sleeps or reads a clock: time advances only through ``step``, so a simulation
driven by the stepped clock is bit-for-bit reproducible (probabilistic faults draw from a
seeded RNG).
"""

from __future__ import annotations

import math
import random
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.dynamixel.constants import (
    ALERT_BIT,
    BAUD_RATE_VALUE,
    HardwareError,
    StatusError,
)
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.sim.dxl_protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
    crc16,
    encode_status,
)
from gelloforce.sim.emulated_servo import EmulatedServo
from gelloforce.sim.leader_physics import DriveCommand, LeaderPhysics, LeaderPhysicsConfig
from gelloforce.sim.operator_hand import N_ARM_JOINTS, OperatorHand, OperatorHandConfig

#: XL330-M288 on the seven joints, XL330-M077 on the trigger, as in the GELLO Panda build.
DEFAULT_MODELS: tuple[int, ...] = (1200,) * 7 + (1190,)
#: Panda "ready" pose (rad) with the trigger open.
DEFAULT_INITIAL_Q_RAD: tuple[float, ...] = (*PANDA_HOME_RAD, 0.0)
#: Full-scale output of the X-series position controller (PWM Limit default).
_PWM_FULL_SCALE = 885.0
_READ_INSTRUCTIONS = frozenset(
    {
        Instruction.READ,
        Instruction.SYNC_READ,
        Instruction.FAST_SYNC_READ,
        Instruction.BULK_READ,
        Instruction.FAST_BULK_READ,
    }
)


@dataclass(frozen=True)
class VirtualGelloConfig:
    """The chain and the arm behind it. Per-servo tuples are in chain order (IDs 1..8)."""

    servo_ids: tuple[int, ...] = tuple(range(1, 9))
    model_numbers: tuple[int, ...] = DEFAULT_MODELS
    #: Baud Rate every servo is configured to (57600 factory default; 4_000_000 for speed).
    baud_rate_bps: int = 57_600
    #: Return Delay Time register (2 us LSB). Stored only: replies are never delayed.
    return_delay_value: int = 250
    #: Planted calibration: shaft angle = sign * (q_true + offset), per servo.
    joint_offsets_rad: tuple[float, ...] = (0.0,) * 8
    joint_signs: tuple[int, ...] = (1,) * 8
    #: Encoder count at shaft angle 0 (before Homing Offset).
    zero_count: int = 2048
    initial_q_rad: tuple[float, ...] = DEFAULT_INITIAL_Q_RAD
    physics: LeaderPhysicsConfig = field(default_factory=LeaderPhysicsConfig)
    hand: OperatorHandConfig = field(default_factory=OperatorHandConfig)
    #: Seed of the RNG behind probabilistic faults.
    seed: int = 0

    def __post_init__(self) -> None:
        n = N_ARM_JOINTS + 1
        for name in (
            "servo_ids",
            "model_numbers",
            "joint_offsets_rad",
            "joint_signs",
            "initial_q_rad",
        ):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"{name} needs {n} entries (7 joints + trigger), got {len(getattr(self, name))}"
                )
        if len(set(self.servo_ids)) != n or not all(0 <= i <= 252 for i in self.servo_ids):
            raise ValueError(f"servo_ids must be {n} distinct IDs in 0..252, got {self.servo_ids}")
        if any(s not in (1, -1) for s in self.joint_signs):
            raise ValueError(f"joint_signs must be +1 or -1, got {self.joint_signs}")
        if self.baud_rate_bps not in BAUD_RATE_VALUE:
            raise ValueError(
                f"baud_rate_bps must be one of {sorted(BAUD_RATE_VALUE)}, got {self.baud_rate_bps}"
            )
        if self.physics.n_joints != n:
            raise ValueError(f"physics config must describe {n} joints")
        if not all(math.isfinite(v) for v in (*self.joint_offsets_rad, *self.initial_q_rad)):
            raise ValueError("offsets and initial pose must be finite")


class FaultKind(StrEnum):
    """Faults a test or a demo can inject into one servo."""

    DROP_REPLIES = "drop_replies"
    CORRUPT_CRC = "corrupt_crc"
    SILENCE = "silence"
    UNSILENCE = "unsilence"
    BROWN_OUT = "brown_out"


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``count`` next replies, or each reply with ``probability`` (not both)."""

    kind: FaultKind
    servo_id: int
    count: int | None = None
    probability: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FaultKind(self.kind))
        if self.count is not None and self.probability is not None:
            raise ValueError("give count or probability, not both")
        if self.count is not None and self.count < 0:
            raise ValueError(f"count must be >= 0, got {self.count}")
        if self.probability is not None and not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"probability must be in [0, 1], got {self.probability}")


@dataclass
class _FaultState:
    drop_count: int = 0
    drop_probability: float = 0.0
    corrupt_count: int = 0
    corrupt_probability: float = 0.0
    silenced: bool = False


@dataclass(frozen=True, slots=True)
class _ServoConstants:
    """Per-servo numbers needed every step, resolved once from the control table."""

    kt_nm_per_a: float
    current_unit_a: float
    counts_per_rad: float
    velocity_unit_rad_s: float
    present_layout: tuple[tuple[str, int, str], ...]  # (struct format, address, register)


class VirtualGello:
    """An emulated 8-servo GELLO; see the module docstring."""

    def __init__(self, config: VirtualGelloConfig | None = None) -> None:
        self.config = config or VirtualGelloConfig()
        c = self.config
        baud_value = BAUD_RATE_VALUE[c.baud_rate_bps]
        self.servos: list[EmulatedServo] = [
            EmulatedServo(
                sid, model, baud_rate_value=baud_value, return_delay_value=c.return_delay_value
            )
            for sid, model in zip(c.servo_ids, c.model_numbers, strict=True)
        ]
        self._constants = [self._resolve_constants(s) for s in self.servos]
        self._sign = np.asarray(c.joint_signs, dtype=float)
        self._offset = np.asarray(c.joint_offsets_rad, dtype=float)
        self.physics = LeaderPhysics(c.physics, q_rad=np.asarray(c.initial_q_rad, dtype=float))
        arm_q = np.asarray(c.initial_q_rad[:N_ARM_JOINTS])
        hand_cfg = c.hand
        gripper0 = (c.initial_q_rad[-1] - hand_cfg.gripper_open_rad) / (
            hand_cfg.gripper_closed_rad - hand_cfg.gripper_open_rad
        )
        self.hand = OperatorHand(hand_cfg, arm_q, float(min(1.0, max(0.0, gripper0))))
        self.time_s = 0.0
        self._rng = random.Random(c.seed)
        self._faults = [_FaultState() for _ in self.servos]
        self._fault_of = {
            id(servo): fault for servo, fault in zip(self.servos, self._faults, strict=True)
        }
        self._parser = PacketParser()
        self._link_baud: int | None = None
        #: Guards all state; transports hold it while handling a packet or stepping.
        self.lock = threading.RLock()
        self._by_id: dict[int, int] = {}
        self._drive: DriveCommand | None = None
        self._present_params: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.zeros(0),) * 3
        self._counts_per_rad = np.array([k.counts_per_rad for k in self._constants])
        self._velocity_unit = np.array([k.velocity_unit_rad_s for k in self._constants])
        self._current_unit = np.array([k.current_unit_a for k in self._constants])
        self._refresh_ids()
        self._write_present_registers()
        self._handlers: dict[int, Callable[[Packet], list[bytes]]] = {
            Instruction.PING: self._ping,
            Instruction.READ: self._read,
            Instruction.WRITE: self._write,
            Instruction.REG_WRITE: self._reg_write,
            Instruction.ACTION: self._action,
            Instruction.FACTORY_RESET: self._factory_reset,
            Instruction.REBOOT: self._reboot,
            Instruction.SYNC_READ: self._sync_read,
            Instruction.FAST_SYNC_READ: self._fast_sync_read,
            Instruction.SYNC_WRITE: self._sync_write,
            Instruction.BULK_READ: self._bulk_read,
            Instruction.BULK_WRITE: self._bulk_write,
        }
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

    def true_joint_velocities(self) -> np.ndarray:
        return self.physics.dq_rad_s[:N_ARM_JOINTS].copy()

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
                self.physics.step(dt_s, self._drive_command(), self.hand)
                self.time_s += dt_s
            for servo in self.servos:
                if not servo.watchdog_error:
                    servo.update_watchdog(self.time_s)
                    if servo.watchdog_error:
                        self._drive = None
            self._write_present_registers()

    def _drive_command(self) -> DriveCommand:
        """Motor inputs from the control tables, rebuilt only after something wrote to them."""
        if self._drive is not None:
            return self._drive
        n = len(self.servos)
        drive = DriveCommand.idle(n)
        drive.sign = self._sign
        drive.offset_rad = self._offset
        zero = self.config.zero_count
        homing = np.zeros(n)
        limit_raw = np.ones(n)
        moving_threshold = np.zeros(n)
        for i, (servo, k) in enumerate(zip(self.servos, self._constants, strict=True)):
            homing[i] = servo.get(Reg.HOMING_OFFSET)
            limit_raw[i] = max(1, servo.get(Reg.CURRENT_LIMIT))
            moving_threshold[i] = servo.get("Moving Threshold")
            drive.torque_constant_nm_per_a[i] = k.kt_nm_per_a
            drive.torque_on[i] = servo.torque_enabled and not servo.watchdog_error
            limit_a = servo.get(Reg.CURRENT_LIMIT) * k.current_unit_a
            drive.mode[i] = servo.get(Reg.OPERATING_MODE)
            drive.current_limit_a[i] = limit_a
            drive.goal_current_a[i] = servo.get(Reg.GOAL_CURRENT) * k.current_unit_a
            goal_counts = servo.get(Reg.GOAL_POSITION) - homing[i] - zero
            drive.goal_shaft_rad[i] = goal_counts / k.counts_per_rad
            # Position controller output, full scale (885) mapped to the Current Limit.
            amps_per_count = limit_a / _PWM_FULL_SCALE
            drive.kp_a_per_rad[i] = (
                servo.get(Reg.POSITION_P_GAIN) / 128.0 * k.counts_per_rad * amps_per_count
            )
            drive.kd_a_per_rad_s[i] = (
                servo.get(Reg.POSITION_D_GAIN) / 16.0 * k.counts_per_rad * 1e-3 * amps_per_count
            )
        self._present_params = (homing, limit_raw, moving_threshold)
        self._drive = drive
        return drive

    def _write_present_registers(self) -> None:
        self._drive_command()  # make sure the per-servo register parameters are current
        homing, limit_raw, moving_threshold = self._present_params
        shaft = self._sign * (self.physics.q_rad + self._offset)
        position = np.rint(self.config.zero_count + shaft * self._counts_per_rad) + homing
        velocity = np.rint(self._sign * self.physics.dq_rad_s / self._velocity_unit)
        current = np.rint(self.physics.motor_current_a / self._current_unit)
        pwm = np.rint(_PWM_FULL_SCALE * np.clip(current / limit_raw, -1.0, 1.0))
        moving = np.abs(velocity) > moving_threshold
        tick = int(self.time_s * 1000) % 32768
        columns = {
            Reg.PRESENT_POSITION: np.clip(position, -(2**31), 2**31 - 1).astype(int).tolist(),
            Reg.PRESENT_VELOCITY: np.clip(velocity, -(2**31), 2**31 - 1).astype(int).tolist(),
            Reg.PRESENT_CURRENT: np.clip(current, -(2**15), 2**15 - 1).astype(int).tolist(),
            Reg.PRESENT_PWM: pwm.astype(int).tolist(),
            Reg.MOVING: moving.astype(int).tolist(),
            "Realtime Tick": [tick] * len(self.servos),
        }
        for i, (servo, k) in enumerate(zip(self.servos, self._constants, strict=True)):
            memory = servo.memory
            for fmt, address, name in k.present_layout:
                struct.pack_into(fmt, memory, address, columns[name][i])

    @staticmethod
    def _resolve_constants(servo: EmulatedServo) -> _ServoConstants:
        table = servo.table
        formats = {
            (1, True): "<b",
            (1, False): "<B",
            (2, True): "<h",
            (2, False): "<H",
            (4, True): "<i",
            (4, False): "<I",
        }
        layout = []
        for name, signed in (
            (Reg.PRESENT_POSITION, True),
            (Reg.PRESENT_VELOCITY, True),
            (Reg.PRESENT_CURRENT, True),
            (Reg.PRESENT_PWM, True),
            (Reg.MOVING, False),
            ("Realtime Tick", False),
        ):
            if name in table:
                reg = table[name]
                layout.append((formats[(reg.size, signed)], reg.address, name))
        return _ServoConstants(
            kt_nm_per_a=servo.spec.torque_constant_nm_per_a,
            current_unit_a=servo.spec.current_unit_ma / 1000.0,
            counts_per_rad=table.counts_per_rev / (2 * math.pi),
            velocity_unit_rad_s=table.velocity_unit_rad_s,
            present_layout=tuple(layout),
        )

    # ------------------------------------------------------------------ protocol
    def handle(self, data: bytes, baud_rate_bps: int | None = None) -> bytes:
        """Feed raw bytes (one or more instruction packets, possibly partial); return replies.

        ``baud_rate_bps`` is the host's line speed: only servos set to that Baud Rate hear
        the packet, as on a real bus. ``None`` means every servo hears it.
        """
        with self.lock:
            return b"".join(self.handle_packet(p, baud_rate_bps) for p in self._parser.feed(data))

    def handle_packet(self, packet: Packet, baud_rate_bps: int | None = None) -> bytes:
        """Process one framed instruction packet; the bytes the bus would carry back."""
        with self.lock:
            self._link_baud = baud_rate_bps
            if packet.instruction == Instruction.STATUS:
                return b""  # another device's reply (or our own echo): not for us
            if not packet.crc_ok:
                return self._crc_error(packet)
            for servo in self._addressed(packet.servo_id):
                servo.contact(self.time_s)
            handler = self._handlers.get(packet.instruction)
            if (
                packet.instruction not in _READ_INSTRUCTIONS
                and packet.instruction != Instruction.PING
            ):
                self._drive = None  # the host may have changed a control table
            if handler is None:
                if packet.servo_id == BROADCAST_ID:
                    return b""
                return b"".join(
                    self._reply(s, packet.instruction, StatusError.INSTRUCTION)
                    for s in self._addressed(packet.servo_id)
                )
            return b"".join(handler(packet))

    def _addressed(self, servo_id: int) -> list[EmulatedServo]:
        """Servos that hear a packet for ``servo_id``: present, not silenced, same baud rate."""
        baud = self._link_baud
        if servo_id == BROADCAST_ID:
            return [
                s
                for s, f in zip(self.servos, self._faults, strict=True)
                if not f.silenced and (baud is None or s.baud_rate_bps == baud)
            ]
        index = self._by_id.get(servo_id)
        if index is None or self._faults[index].silenced:
            return []
        servo = self.servos[index]
        return [servo] if baud is None or servo.baud_rate_bps == baud else []

    def _refresh_ids(self) -> None:
        self._by_id = {}
        for index, servo in enumerate(self.servos):
            # Two servos with one ID both answer on a real bus (garbled); the first wins here.
            self._by_id.setdefault(servo.servo_id, index)

    def _status_error(self, servo: EmulatedServo, error: int) -> int:
        return error | (ALERT_BIT if servo.hardware_error_status else 0)

    def _reply(
        self,
        servo: EmulatedServo,
        instruction: int,
        error: int,
        params: bytes = b"",
        as_of: tuple[int, int] | None = None,
    ) -> bytes:
        """A status packet from ``servo``, subject to Status Return Level and injected faults.

        ``as_of`` is (ID, Status Return Level) when the packet arrived: a write that changes
        either is still answered under the old values, as the firmware does.
        """
        servo_id, level = (
            as_of if as_of is not None else (servo.servo_id, servo.status_return_level)
        )
        if instruction != Instruction.PING and (
            level == 0 or (level == 1 and instruction not in _READ_INSTRUCTIONS)
        ):
            return b""
        packet = encode_status(servo_id, self._status_error(servo, error), params)
        return self._apply_faults(servo, packet)

    def _apply_faults(self, servo: EmulatedServo, packet: bytes) -> bytes:
        fault = self._fault_of[id(servo)]
        if fault.silenced:
            return b""
        if fault.drop_count > 0:
            fault.drop_count -= 1
            return b""
        if fault.drop_probability and self._rng.random() < fault.drop_probability:
            return b""
        corrupt = False
        if fault.corrupt_count > 0:
            fault.corrupt_count -= 1
            corrupt = True
        elif fault.corrupt_probability and self._rng.random() < fault.corrupt_probability:
            corrupt = True
        if corrupt:
            packet = packet[:-1] + bytes((packet[-1] ^ 0xFF,))
        return packet

    def _crc_error(self, packet: Packet) -> bytes:
        # A servo whose ID matches answers a bad-CRC instruction with CRC Error (0x03);
        # broadcast packets with a bad CRC get no answer (they never do, except PING).
        if packet.servo_id == BROADCAST_ID:
            return b""
        return b"".join(
            self._reply(s, packet.instruction, StatusError.CRC)
            for s in self._addressed(packet.servo_id)
        )

    # -- instruction handlers: each returns the replies in bus order
    def _ping(self, packet: Packet) -> list[bytes]:
        servos = self._addressed(packet.servo_id)
        if packet.servo_id == BROADCAST_ID:
            servos = sorted(servos, key=lambda s: s.servo_id)
        replies = []
        for servo in servos:
            model = servo.model_number
            params = bytes((model & 0xFF, model >> 8, servo.get(Reg.FIRMWARE_VERSION)))
            replies.append(self._reply(servo, Instruction.PING, StatusError.NONE, params))
        return replies

    def _read_reply(
        self, servo: EmulatedServo, instruction: int, address: int, length: int
    ) -> bytes:
        error, data = servo.read(address, length)
        if error:
            # Pad with zeros: the SDK indexes the data it asked for even on an error reply.
            data = bytes(max(0, min(length, 1024)))
        return self._reply(servo, instruction, error, data)

    def _read(self, packet: Packet) -> list[bytes]:
        if packet.servo_id == BROADCAST_ID:
            return []
        servos = self._addressed(packet.servo_id)
        if len(packet.params) != 4:
            return [self._reply(s, packet.instruction, StatusError.INSTRUCTION) for s in servos]
        address, length = struct.unpack_from("<HH", packet.params)
        return [self._read_reply(s, packet.instruction, address, length) for s in servos]

    def _write(self, packet: Packet) -> list[bytes]:
        servos = self._addressed(packet.servo_id)
        if len(packet.params) < 3:
            return (
                []
                if packet.servo_id == BROADCAST_ID
                else [self._reply(s, packet.instruction, StatusError.INSTRUCTION) for s in servos]
            )
        address = packet.params[0] | (packet.params[1] << 8)
        data = packet.params[2:]
        replies = []
        for servo in servos:
            as_of = (servo.servo_id, servo.status_return_level)
            error = servo.write(address, data, self.time_s)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error, as_of=as_of))
        if address < 64:
            self._refresh_ids()
        return replies

    def _reg_write(self, packet: Packet) -> list[bytes]:
        servos = self._addressed(packet.servo_id)
        if len(packet.params) < 3:
            return (
                []
                if packet.servo_id == BROADCAST_ID
                else [self._reply(s, packet.instruction, StatusError.INSTRUCTION) for s in servos]
            )
        address = packet.params[0] | (packet.params[1] << 8)
        data = packet.params[2:]
        replies = []
        for servo in servos:
            error = servo.check_write(address, data)
            if not error:
                servo.registered_write = (address, data)
                servo.poke("Registered Instruction", 1)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error))
        return replies

    def _action(self, packet: Packet) -> list[bytes]:
        replies = []
        for servo in self._addressed(packet.servo_id):
            pending = servo.registered_write
            error = StatusError.INSTRUCTION if pending is None else StatusError.NONE
            if pending is not None:
                servo.registered_write = None
                servo.poke("Registered Instruction", 0)
                error = servo.write(pending[0], pending[1], self.time_s)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error))
        self._refresh_ids()
        return replies

    def _factory_reset(self, packet: Packet) -> list[bytes]:
        if packet.servo_id == BROADCAST_ID:
            return []  # the firmware ignores a broadcast factory reset
        replies = []
        for servo in self._addressed(packet.servo_id):
            if servo.torque_enabled:
                replies.append(self._reply(servo, packet.instruction, StatusError.ACCESS))
                continue
            replies.append(self._reply(servo, packet.instruction, StatusError.NONE))
            servo.factory_reset(packet.params[0] if packet.params else 0xFF)
        self._refresh_ids()
        self._write_present_registers()
        return replies

    def _reboot(self, packet: Packet) -> list[bytes]:
        replies = []
        for servo in self._addressed(packet.servo_id):
            # The status goes out before the restart, so it still carries the Alert bit.
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, StatusError.NONE))
            servo.reboot()
            servo.contact(self.time_s)
        self._write_present_registers()
        return replies

    def _sync_targets(self, packet: Packet) -> tuple[int, int, bytes] | None:
        if packet.servo_id != BROADCAST_ID or len(packet.params) < 4:
            return None
        address, length = struct.unpack_from("<HH", packet.params)
        return address, length, packet.params[4:]

    def _sync_read(self, packet: Packet) -> list[bytes]:
        parsed = self._sync_targets(packet)
        if parsed is None:
            return []
        address, length, ids = parsed
        replies = []
        for servo_id in ids:
            for servo in self._addressed(servo_id):
                replies.append(self._read_reply(servo, packet.instruction, address, length))
        return replies

    def _fast_sync_read(self, packet: Packet) -> list[bytes]:
        """One status packet from ID 0xFE with [ERR ID DATA CRC] per servo (e-manual layout).

        Each servo appends its segment to the packet the previous one started; a segment's
        two CRC bytes are the running CRC of the whole packet so far, so the last segment's
        CRC is the packet CRC the host checks. A dropped or silent servo leaves a gap that
        makes the packet short, which the host reports as a timeout or corrupt packet.
        """
        parsed = self._sync_targets(packet)
        if parsed is None:
            return []
        address, length, ids = parsed
        servos = [s for sid in ids for s in self._addressed(sid)]
        if not servos:
            return []
        total_len = 1 + len(servos) * (length + 4)  # INST + segments (last CRC included)
        head = bytes(
            (
                0xFF,
                0xFF,
                0xFD,
                0x00,
                BROADCAST_ID,
                total_len & 0xFF,
                total_len >> 8,
                Instruction.STATUS,
            )
        )
        out = bytearray(head)
        crc = crc16(head)
        for servo in servos:
            error, data = servo.read(address, length)
            if error:
                data = bytes(length)
            segment = bytes((self._status_error(servo, error), servo.servo_id)) + data
            crc = crc16(segment, crc)
            crc_bytes = bytes((crc & 0xFF, crc >> 8))
            crc = crc16(crc_bytes, crc)  # the next segment's CRC runs over these bytes too
            out += self._apply_faults(servo, segment + crc_bytes)
        return [bytes(out)]

    def _sync_write(self, packet: Packet) -> list[bytes]:
        parsed = self._sync_targets(packet)
        if parsed is None or parsed[1] == 0:
            return []
        address, length, body = parsed
        for start in range(0, len(body) - length, length + 1):
            for servo in self._addressed(body[start]):
                servo.write(address, body[start + 1 : start + 1 + length], self.time_s)
        if address < 64:
            self._refresh_ids()
        return []

    @staticmethod
    def _bulk_read_entries(params: bytes) -> Iterator[tuple[int, int, int]]:
        """(ID, address, length) blocks of a BULK_READ; a truncated tail is ignored."""
        for pos in range(0, len(params) - 4, 5):
            address, length = struct.unpack_from("<HH", params, pos + 1)
            yield params[pos], address, length

    @staticmethod
    def _bulk_write_entries(params: bytes) -> Iterator[tuple[int, int, bytes]]:
        """(ID, address, data) blocks of a BULK_WRITE; a truncated tail is ignored."""
        pos = 0
        while pos + 5 <= len(params):
            address, length = struct.unpack_from("<HH", params, pos + 1)
            servo_id, pos = params[pos], pos + 5
            if pos + length > len(params):
                return
            yield servo_id, address, params[pos : pos + length]
            pos += length

    def _bulk_read(self, packet: Packet) -> list[bytes]:
        if packet.servo_id != BROADCAST_ID:
            return []
        replies = []
        for servo_id, address, length in self._bulk_read_entries(packet.params):
            for servo in self._addressed(servo_id):
                replies.append(self._read_reply(servo, packet.instruction, address, length))
        return replies

    def _bulk_write(self, packet: Packet) -> list[bytes]:
        if packet.servo_id != BROADCAST_ID:
            return []
        for servo_id, address, data in self._bulk_write_entries(packet.params):
            for servo in self._addressed(servo_id):
                servo.write(address, data, self.time_s)
        self._refresh_ids()
        return []

    # ------------------------------------------------------------------ faults
    def _fault(self, servo_id: int) -> _FaultState:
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
            fault = self._fault(servo_id)
            if spec.probability is not None:
                fault.drop_probability = spec.probability
            else:
                fault.drop_count = 1 if spec.count is None else spec.count

    def corrupt_crc(
        self, servo_id: int, count: int | None = None, probability: float | None = None
    ) -> None:
        """Flip the CRC of the next ``count`` replies (default 1), or each with ``probability``."""
        spec = FaultSpec(FaultKind.CORRUPT_CRC, servo_id, count, probability)
        with self.lock:
            fault = self._fault(servo_id)
            if spec.probability is not None:
                fault.corrupt_probability = spec.probability
            else:
                fault.corrupt_count = 1 if spec.count is None else spec.count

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
            self._drive = None

    def clear_faults(self, servo_id: int | None = None) -> None:
        """Remove injected communication faults (not latched hardware errors: REBOOT those)."""
        with self.lock:
            for servo, fault in zip(self.servos, self._faults, strict=True):
                if servo_id is None or servo.servo_id == servo_id:
                    fault.__init__()  # type: ignore[misc]
