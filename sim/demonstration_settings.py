"""How scripted demonstrations are recorded, apart from the recording itself (which needs
MuJoCo): ``gelloforce record``'s options read their defaults from here, as the
experiment's recording stage fills it, so each default is written once."""

from __future__ import annotations

from dataclasses import dataclass

from gelloforce.control.clock import CLOCKS
from gelloforce.control.loop import LoopConfig


@dataclass
class DemonstrationSettings:
    """How demonstrations are recorded (all of it ends up in each episode's metadata)."""

    task: str
    episodes: int = 25
    """The paper's 25 demonstrations per task."""
    controller: str = LoopConfig.controller
    k_f: float = LoopConfig.k_f
    rate_hz: float = LoopConfig.rate_hz
    clock: str = "stepped"
    cameras: dict[str, tuple[int, int]] | None = None
    seed_start: int = 0
    expert_variation: bool = False
    """Operator-like variation in the expert (random speed, pauses, missed first grasps);
    off by default: randomness a policy cannot observe is label noise to it."""
    miss_fraction: float | None = None
    """Chance that an episode's first grasp is missed on purpose and recovered
    (``ExpertConfig.miss_probability``; None: the expert's own, 0 or 0.15 with
    ``expert_variation``). Each episode's metadata says whether it has one
    (``planted_miss``)."""
    dart_fraction: float = 0.0
    """Share of episodes recorded with DART noise in free-space phases (:mod:`gelloforce.sim.dart`)."""
    dart_sigma_rad: float = 0.03
    env_state: bool = True
    """Store the task objects' state with every step (for the diagnostic learner)."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError("episodes must be >= 1")
        if not 0.0 <= self.dart_fraction <= 1.0:
            raise ValueError(f"dart_fraction must be in [0, 1], got {self.dart_fraction}")
        if self.miss_fraction is not None and not 0.0 <= self.miss_fraction <= 1.0:
            raise ValueError(f"miss_fraction must be in [0, 1], got {self.miss_fraction}")
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {sorted(CLOCKS)}")
        self.cameras = dict(self.cameras or {})
