"""Scripted demonstrations: the expert drives the virtual GELLO, the recorder keeps it all."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from gelloforce.control.clock import CLOCKS
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.sim.dart import DartConfig, DartOperator
from gelloforce.sim.demonstration_settings import DemonstrationSettings
from gelloforce.sim.episode_runner import EpisodeResult, run_episode

if TYPE_CHECKING:
    import numpy as np

    from gelloforce.control.rig import Rig
    from gelloforce.sim.experts.base import ScriptedExpert

SUMMARY_NAME = "recording_summary.json"


def make_loop(
    rig: Rig,
    controller: str = LoopConfig.controller,
    k_f: float = LoopConfig.k_f,
    rate_hz: float = LoopConfig.rate_hz,
    clock: str = DemonstrationSettings.clock,
) -> TeleopLoop:
    """The FP loop as `gelloforce record` runs it, on the sim rig or a real one (stepped
    clock by default)."""
    config = LoopConfig(rate_hz=rate_hz, controller=controller, k_f=k_f)
    return TeleopLoop.for_rig(rig, config, clock=CLOCKS[clock](rate_hz))


class _Station:
    """One rig, loop and recorder that records episodes one seed at a time."""

    def __init__(self, settings: DemonstrationSettings) -> None:
        from gelloforce.episode.metadata import software_version
        from gelloforce.sim.rig import SimRigConfig, build_sim_rig

        self.settings = settings
        self.rig = rig = build_sim_rig(SimRigConfig(task=settings.task, seed=settings.seed_start))
        self.loop = make_loop(
            rig, settings.controller, settings.k_f, settings.rate_hz, settings.clock
        )
        self.dart = DartConfig(fraction=settings.dart_fraction, sigma_rad=settings.dart_sigma_rad)
        self.operator: ScriptedExpert | DartOperator | None = None

        def label_offset() -> np.ndarray | None:
            current = self.operator
            return current.label_offset() if isinstance(current, DartOperator) else None

        def env_state() -> np.ndarray:
            return rig.task.env_state(rig.follower.model, rig.follower.data)

        self.recorder = EpisodeRecorder(
            settings.rate_hz,
            # Demonstrations must be complete: the tick waits for a writer that is behind.
            RecordingConfig(cameras=settings.cameras, when_behind="wait"),
            rig if settings.cameras else None,
            env_state=env_state if settings.env_state else None,
            label_offset=label_offset if settings.dart_fraction > 0 else None,
        )
        self.loop.listeners.append(self.recorder.on_sample)
        self.meta = {
            "task": settings.task,
            "operator": "scripted",
            "sim": True,  # ACT's loader aligns actions by this attribute
            "controller": settings.controller,
            "k_f": settings.k_f,
            "rate_hz": settings.rate_hz,
            "software_version": software_version(),
            "calibration": rig.calibration.to_toml(),
            "expert_variation": settings.expert_variation,
            "miss_fraction": settings.miss_fraction,
            # How the cameras were rendered (sim.panda_scene.OFFSCREEN_SAMPLES): rollouts
            # of a policy trained on these images render the same way.
            "render_offsamples": int(rig.follower.model.vis.quality.offsamples),
        }

    def record(self, seed: int, out_dir: Path) -> EpisodeResult:
        from gelloforce.episode import layout
        from gelloforce.sim.experts import make_expert

        settings = self.settings
        expert = make_expert(
            settings.task,
            seed,
            vary=settings.expert_variation,
            miss_probability=settings.miss_fraction,
        )
        self.operator = expert
        meta = dict(self.meta)
        if settings.dart_fraction > 0:
            self.operator = DartOperator(expert, settings.task, self.dart, settings.rate_hz)
            meta["dart"] = {
                "fraction": self.dart.fraction,
                "sigma_rad": self.dart.sigma_rad,
                "correlation_s": self.dart.correlation_s,
                "phases": list(self.operator.phases),
                "noisy": self.operator.noisy(seed),  # the draw reset() will make
            }
        # Named after the seed, unless an older dataset already uses that name.
        taken = any(
            (out_dir / f"episode_{seed}{suffix}").exists()
            for suffix in (*layout.EPISODE_SUFFIXES, *layout.PARTIAL_SUFFIXES)
        )
        try:
            return run_episode(
                self.rig,
                self.loop,
                self.operator,
                seed,
                self.recorder,
                out_dir,
                meta,
                episode_index=None if taken else seed,
            )
        finally:
            if self.recorder.recording:
                self.recorder.discard()

    def close(self) -> None:
        try:
            self.recorder.close()  # its writer thread renders with the rig's scene
        finally:
            self.rig.close()


class DemonstrationSummary(TypedDict):
    """What :func:`record_demonstrations` returns (and writes to ``SUMMARY_NAME``)."""

    settings: dict[str, object]
    episodes: int
    successes: int
    success_rate: float
    seeds: list[int]
    outcomes: list[bool]
    """Per seed of ``seeds``: whether its episode (new or already there) succeeded."""
    new_episodes: list[dict[str, object]]
    """The :class:`EpisodeResult` of each episode recorded by this call."""


_WORKER_STATION: _Station | None = None


def _worker_record(settings: DemonstrationSettings, seed: int, out_dir: str) -> EpisodeResult:
    """Pool task: each worker process builds its station once and keeps it."""
    global _WORKER_STATION
    if _WORKER_STATION is None:
        _WORKER_STATION = _Station(settings)
    return _WORKER_STATION.record(seed, Path(out_dir))


def record_demonstrations(
    settings: DemonstrationSettings,
    out_dir: str | Path,
    progress: bool = True,
    workers: int = 1,
) -> DemonstrationSummary:
    """Record ``settings.episodes`` scripted episodes into ``out_dir``; returns the summary.

    Episodes already present (a previous, interrupted call) are kept and counted: the
    call records only the missing seeds, so it can be re-run to finish a dataset. Each
    episode is ``episode_<seed>.hdf5``. ``workers`` > 1 records seeds in that many
    processes at once (one simulated rig each; the episodes are the same as with one:
    a scene depends on its seed only), so a 2-core machine records twice as fast.
    The workers are started with ``spawn``: a script that calls this with ``workers`` > 1
    must do so under ``if __name__ == "__main__":`` (the CLI does).
    """
    from tqdm import tqdm

    from gelloforce.episode import list_episodes
    from gelloforce.episode.reader import load_metadata
    from gelloforce.sim.experts import EXPERTS

    if settings.task not in EXPERTS:
        raise ValueError(
            f"no scripted expert for {settings.task!r}; experts exist for {sorted(EXPERTS)}"
        )
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out_dir = Path(out_dir)
    done: dict[int, bool] = {}
    if out_dir.is_dir():
        for path in list_episodes(out_dir):
            meta = load_metadata(path)
            done[int(meta["seed"])] = bool(meta.get("success"))
    results: list[EpisodeResult] = []
    seeds = [settings.seed_start + i for i in range(settings.episodes)]
    todo = [seed for seed in seeds if seed not in done]
    bar = tqdm(
        total=len(seeds),
        initial=len(seeds) - len(todo),
        desc=f"record {settings.task}",
        unit="ep",
        disable=not progress,
    )

    def finished(result: EpisodeResult) -> None:
        results.append(result)
        done[result.seed] = result.success
        bar.update(1)
        bar.set_postfix(success=f"{sum(done.values())}/{len(done)}")

    try:
        if workers == 1 or len(todo) <= 1:
            station = _Station(settings)
            try:
                for seed in todo:
                    finished(station.record(seed, out_dir))
            finally:
                station.close()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            context = multiprocessing.get_context("spawn")  # MuJoCo/GL state is per process
            with ProcessPoolExecutor(min(workers, len(todo)), mp_context=context) as pool:
                futures = [
                    pool.submit(_worker_record, settings, seed, str(out_dir)) for seed in todo
                ]
                try:
                    for future in as_completed(futures):
                        finished(future.result())
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
    finally:
        bar.close()
    results.sort(key=lambda r: r.seed)
    outcomes = [done[s] for s in seeds]
    summary: DemonstrationSummary = {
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
