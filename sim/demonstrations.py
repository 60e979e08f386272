"""Scripted demonstrations: the expert drives the virtual GELLO, the recorder keeps it all."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from control.clock import CLOCKS
from control.loop import LoopConfig, TeleopLoop
from control.recorder import EpisodeRecorder, RecordingConfig
from sim.dart import DartConfig, DartOperator
from sim.episode_runner import EpisodeResult, run_episode

SUMMARY_NAME = "recording_summary.json"


@dataclass
class DemonstrationSettings:
    """How demonstrations are recorded (all of it ends up in each episode's metadata)."""

    task: str
    episodes: int = 25
    controller: str = "fp"
    k_f: float = 0.015
    rate_hz: float = 50.0
    clock: str = "stepped"
    cameras: dict[str, tuple[int, int]] | None = None
    seed_start: int = 0
    expert_variation: bool = False
    """Operator-like variation in the expert (random speed, pauses, missed first grasps);
    off by default: randomness a policy cannot observe is label noise to it."""
    dart_fraction: float = 0.0
    """Share of episodes recorded with DART noise in free-space phases (:mod:`sim.dart`)."""
    dart_sigma_rad: float = 0.03
    env_state: bool = True
    """Store the task objects' state with every step (for the diagnostic learner)."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError("episodes must be >= 1")
        if not 0.0 <= self.dart_fraction <= 1.0:
            raise ValueError(f"dart_fraction must be in [0, 1], got {self.dart_fraction}")
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {sorted(CLOCKS)}")
        self.cameras = dict(self.cameras or {})


def make_loop(
    rig: Any,
    controller: str = "fp",
    k_f: float = 0.015,
    rate_hz: float = 50.0,
    clock: str = "stepped",
) -> TeleopLoop:
    """The FP loop on the sim rig as `gelloforce record` runs it (stepped clock by default)."""
    config = LoopConfig(rate_hz=rate_hz, controller=controller, k_f=k_f)
    return TeleopLoop.for_rig(rig, config, clock=CLOCKS[clock](rate_hz))


def record_demonstrations(
    settings: DemonstrationSettings, out_dir: str | Path, progress: bool = True
) -> dict[str, Any]:
    """Record ``settings.episodes`` scripted episodes into ``out_dir``; returns the summary.

    Episodes already present (a previous, interrupted call) are kept and counted: the
    call records only the missing seeds, so it can be re-run to finish a dataset.
    """
    from tqdm import tqdm

    from learning.episode import list_episodes, load_episode
    from learning.episode.metadata import software_version
    from sim.experts import EXPERTS, make_expert
    from sim.rig import SimRigConfig, build_sim_rig

    if settings.task not in EXPERTS:
        raise ValueError(
            f"no scripted expert for {settings.task!r}; experts exist for {sorted(EXPERTS)}"
        )
    out_dir = Path(out_dir)
    done: dict[int, bool] = {}
    if out_dir.is_dir():
        for path in list_episodes(out_dir):
            meta = load_episode(path, load_images=False).metadata
            done[int(meta["seed"])] = bool(meta.get("success"))
    rig = build_sim_rig(SimRigConfig(task=settings.task, seed=settings.seed_start))
    loop = make_loop(rig, settings.controller, settings.k_f, settings.rate_hz, settings.clock)
    dart = DartConfig(fraction=settings.dart_fraction, sigma_rad=settings.dart_sigma_rad)
    operator: list[Any] = [None]  # the current episode's operator, for the label hook

    def label_offset() -> Any:
        current = operator[0]
        return current.label_offset() if isinstance(current, DartOperator) else None

    def env_state() -> Any:
        return rig.task.env_state(rig.follower.model, rig.follower.data)

    recorder = EpisodeRecorder(
        settings.rate_hz,
        RecordingConfig(cameras=settings.cameras),
        rig.render if settings.cameras else None,
        env_state=env_state if settings.env_state else None,
        label_offset=label_offset if settings.dart_fraction > 0 else None,
    )
    loop.listeners.append(recorder.on_sample)
    meta = {
        "task": settings.task,
        "operator": "scripted",
        "controller": settings.controller,
        "k_f": settings.k_f,
        "rate_hz": settings.rate_hz,
        "software_version": software_version(),
        "calibration": rig.calibration.to_toml(),
    }
    results: list[EpisodeResult] = []
    seeds = [settings.seed_start + i for i in range(settings.episodes)]
    bar = tqdm(seeds, desc=f"record {settings.task}", unit="ep", disable=not progress)
    try:
        for seed in bar:
            if seed in done:
                continue
            expert = make_expert(settings.task, seed, vary=settings.expert_variation)
            operator[0] = (
                DartOperator(expert, settings.task, dart, settings.rate_hz)
                if settings.dart_fraction > 0
                else expert
            )
            episode_meta = {**meta, "expert_variation": settings.expert_variation}
            if isinstance(operator[0], DartOperator):
                # reset() below decides; the same seed always draws the same answer.
                episode_meta["dart"] = {
                    "fraction": dart.fraction,
                    "sigma_rad": dart.sigma_rad,
                    "correlation_s": dart.correlation_s,
                    "phases": list(operator[0].phases),
                    "noisy": operator[0].noisy(seed),
                }
            result = run_episode(rig, loop, operator[0], seed, recorder, out_dir, episode_meta)
            results.append(result)
            done[seed] = result.success
            bar.set_postfix(success=f"{sum(done.values())}/{len(done)}")
    finally:
        if recorder.recording:
            recorder.discard()
        rig.close()
    outcomes = [done[s] for s in seeds]
    summary = {
        "settings": asdict(settings),
        "episodes": len(seeds),
        "successes": int(sum(outcomes)),
        "success_rate": float(sum(outcomes) / len(seeds)),
        "seeds": seeds,
        "outcomes": outcomes,
        "new_episodes": [asdict(r) for r in results],
    }
    (out_dir / SUMMARY_NAME).write_text(json.dumps(summary, indent=2))
    return summary
