"""Run a scripted expert for whole episodes through the real teleoperation loop.

This is what the tests and the success-rate measurement use, and a reference for the
recorder: per tick, ``loop.tick()`` → ``expert.act(sample, rig)`` →
``rig.set_hand_target(...)``. Nothing else moves the rig.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gelloforce.control.loop import LoopConfig
from gelloforce.sim.demonstrations import make_loop  # the loop `gelloforce record` uses
from gelloforce.sim.episode_runner import run_episode as run_shared_episode
from gelloforce.sim.experts.base import Expert, ExpertAction

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig

__all__ = ["EpisodeOutcome", "make_loop", "run_episode"]


@dataclass(frozen=True)
class EpisodeOutcome:
    """How one scripted episode went."""

    task: str
    seed: int
    success: bool
    duration_s: float
    """Simulated time from engaging to the expert's ``done`` (or the time limit)."""
    recoveries: int
    gave_up: bool
    timed_out: bool
    phases: tuple[tuple[float, str], ...]
    metrics: dict[str, float] = field(default_factory=dict)
    fault: str | None = None


def run_episode(
    rig: SimRig,
    expert: Expert,
    seed: int,
    controller: str = LoopConfig.controller,
    k_f: float = LoopConfig.k_f,
    rate_hz: float = LoopConfig.rate_hz,
    on_tick: Callable[[LoopSample, ExpertAction], None] | None = None,
) -> EpisodeOutcome:
    """Reset the rig to ``seed``, calibrate, engage and let the expert play one episode.

    The episode itself is :func:`sim.episode_runner.run_episode`, the one the recorder and
    the policy rollouts use, stopping at the expert's ``done`` (no settle time); this adds
    what only a scripted expert knows: its recoveries, whether it gave up, its phases.
    """
    loop = make_loop(rig, controller=controller, k_f=k_f, rate_hz=rate_hz)
    result = run_shared_episode(
        rig,
        loop,
        expert,
        seed,
        linger_s=0.0,
        on_tick=on_tick,
    )
    log = getattr(expert, "log", None)
    return EpisodeOutcome(
        task=rig.task.name,
        seed=seed,
        success=result.success,
        duration_s=result.sim_duration_s,
        recoveries=int(getattr(log, "recoveries", 0)),
        gave_up=bool(getattr(log, "gave_up", False)),
        timed_out=result.timed_out,
        phases=tuple(getattr(log, "phases", ())),
        metrics=result.metrics,
        fault=result.fault,
    )
