"""An operator that plays a recorded episode's leader targets back through the hand.

What a perfect policy would do: command, tick by tick, exactly the leader joint targets
the demonstration recorded, open loop, through the whole teleoperation stack (hand →
GELLO → bus → FP loop → follower). If this succeeds and a policy does not, the policy
is at fault, not the rollout path (``gelloforce replay --through-loop``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.sim.episode_runner import OperatorAction

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig


@dataclass
class PlaybackOperator:
    """Replays ``actions`` ((T, 8): 7 leader joints + trigger) one per control tick."""

    actions: np.ndarray
    max_duration_s: float = 60.0
    _step: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self.actions = np.asarray(self.actions, dtype=float)
        if self.actions.ndim != 2 or self.actions.shape[1] != 8 or not len(self.actions):
            raise ValueError(f"actions must be (T, 8) with T >= 1, got {self.actions.shape}")

    def reset(self, rig: SimRig, seed: int) -> None:
        self._step = 0

    def act(self, sample: LoopSample, rig: SimRig) -> OperatorAction:
        row = self.actions[min(self._step, len(self.actions) - 1)]
        self._step += 1
        return OperatorAction(
            q_hand_rad=row[:7],
            gripper=float(row[7]),
            done=self._step >= len(self.actions),
            phase="playback",
        )
