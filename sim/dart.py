"""DART-style noise injection for scripted demonstrations (Laskey et al., 2017).

A policy trained only on an expert's clean trajectories has never seen the states its
own small errors lead to, so in closed loop the errors compound (the first ACT runs
drifted off every demonstration they had fitted). DART perturbs what is *executed*
while the demonstration keeps what the expert *meant*: here a slowly varying joint
offset (an Ornstein-Uhlenbeck process) is added to the hand target in free-space
phases, the follower really goes off course, the expert (closed loop on the follower's
measured joints) really corrects, and the recorder subtracts the offset from the stored
action, so the labels are the expert's corrections from the perturbed states.

Noise is only injected where a perturbation is harmless and the correction is
informative (reaching, carrying); it fades in and out over ``fade_s`` at phase
boundaries so grasps and releases are always executed clean.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.loop import LoopConfig

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.experts.base import ExpertAction, ExpertLog, ScriptedExpert
    from gelloforce.sim.rig import SimRig

#: Free-space phases of each task's expert where noise is injected.
NOISY_PHASES: dict[str, tuple[str, ...]] = {
    "nut_assembly": ("reach", "carry"),
    "door_opening": ("reach",),
    "drawer_opening": ("reach",),
    "whiteboard_erasing": ("reach", "rewipe"),
}


@dataclass(frozen=True)
class DartConfig:
    """How much and where (units in names)."""

    fraction: float = 0.5
    """Share of episodes that get noise (drawn per episode from its seed)."""
    sigma_rad: float = 0.03
    """Stationary standard deviation of the offset on each arm joint."""
    correlation_s: float = 0.4
    """Time constant of the Ornstein-Uhlenbeck process: slow compared with a tick."""
    fade_s: float = 0.3
    """Ramp of the noise gain when a noisy phase begins or ends."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"fraction must be in [0, 1], got {self.fraction}")
        for name in ("correlation_s", "fade_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.sigma_rad < 0.0:
            raise ValueError(f"sigma_rad must be >= 0, got {self.sigma_rad}")


class DartOperator:
    """Wraps an expert: same phases and ``done``, noisier hand, clean labels.

    Give :meth:`label_offset` to :class:`control.recorder.EpisodeRecorder` so the stored
    action is the expert's clean target.
    """

    def __init__(
        self,
        expert: ScriptedExpert,
        task: str,
        config: DartConfig | None = None,
        rate_hz: float = LoopConfig.rate_hz,
    ) -> None:
        self.expert = expert
        self.config = config or DartConfig()
        self.phases = NOISY_PHASES.get(task, ())
        self.dt_s = 1.0 / rate_hz
        self.active = False
        self._noise = np.zeros(7)
        self._gain = 0.0
        self.offset_rad = np.zeros(7)
        self._rng = np.random.default_rng(0)

    @property
    def max_duration_s(self) -> float:
        return float(self.expert.max_duration_s)

    @property
    def log(self) -> ExpertLog:
        return self.expert.log

    def noisy(self, seed: int) -> bool:
        """Whether the episode of ``seed`` gets noise (the draw :meth:`reset` makes)."""
        return bool(np.random.default_rng([int(seed), 0xDA27]).random() < self.config.fraction)

    def reset(self, rig: SimRig, seed: int) -> None:
        self.expert.reset(rig, seed)
        # Its own stream, so switching DART on leaves the expert's plan unchanged.
        self._rng = np.random.default_rng([int(seed), 0xDA27])
        self.active = bool(self._rng.random() < self.config.fraction)
        self._noise = np.zeros(7)
        self._gain = 0.0
        self.offset_rad = np.zeros(7)

    def label_offset(self) -> np.ndarray:
        """The offset in the hand target now (what the recorder removes from the label)."""
        return self.offset_rad.copy()

    def act(self, sample: LoopSample, rig: SimRig) -> ExpertAction:
        action = self.expert.act(sample, rig)
        if not self.active:
            return action
        cfg = self.config
        decay = np.exp(-self.dt_s / cfg.correlation_s)
        self._noise = decay * self._noise + cfg.sigma_rad * np.sqrt(
            1.0 - decay**2
        ) * self._rng.standard_normal(7)
        want = 1.0 if (action.phase in self.phases and not action.done) else 0.0
        step = self.dt_s / cfg.fade_s
        self._gain = float(np.clip(self._gain + np.clip(want - self._gain, -step, step), 0, 1))
        self.offset_rad = self._gain * self._noise
        return replace(action, q_hand_rad=np.asarray(action.q_hand_rad) + self.offset_rad)
