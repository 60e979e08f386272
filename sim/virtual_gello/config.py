"""The virtual GELLO's chain (IDs, models, baud rate, planted calibration) and its arm."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.dynamixel.constants import BAUD_RATE_VALUE
from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
from gelloforce.sim.leader_physics import LeaderPhysicsConfig
from gelloforce.sim.operator_hand import N_ARM_JOINTS, OperatorHandConfig

#: XL330-M288 on the seven joints, XL330-M077 on the trigger, as in the GELLO Panda build.
DEFAULT_MODELS: tuple[int, ...] = (1200,) * 7 + (1190,)
#: Panda "ready" pose (rad) with the trigger open.
DEFAULT_INITIAL_Q_RAD: tuple[float, ...] = (*PANDA_HOME_RAD, 0.0)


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
    #: Issue 17: gravity, link masses and stiction on the arm (sim/leader_dynamics.py).
    #: None (default) keeps the decoupled, gravity-free axes of ``physics``.
    rigid_body: LeaderDynamicsConfig | None = None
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
