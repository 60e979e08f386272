"""The default backend: every stage on this machine, in the experiment's own folder.

Recordings first (``record_workers`` processes each), then the legs (train + choose +
evaluate one policy), ``parallel_runs`` at a time. Legs are independent once the
demonstrations exist. On a CPU the small networks do not keep two threads busy
(matrices of 64-128 wide), so two one-thread processes do about twice the work of one
two-thread process; each worker gets its share of the cores. Workers are spawned (not
forked: torch and MuJoCo hold threads) and write every artefact themselves.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.control.parent_death import die_with_parent
from gelloforce.learning.backends.board import StageBoard, write_snapshot
from gelloforce.learning.stages import (
    Leg,
    Stage,
    _Poller,
    eval_stage,
    last_progress,
    leg_progress_files,
    record_stage,
    train_stage,
)

if TYPE_CHECKING:
    from gelloforce.learning.evaluate import StoredEvaluation
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.progress import ProgressBar
    from gelloforce.learning.stages import ProgressFn, StageOutcome
    from gelloforce.learning.storage import Storage


class LocalBackend:
    """Runs stages in this process (or a pool of spawned ones, ``parallel_runs`` > 1)."""

    name = "local"

    def run(
        self,
        stages: list[Stage],
        config: ExperimentConfig,
        storage: Storage,
        board: StageBoard,
        progress: bool,
    ) -> dict[str, StageOutcome]:
        """Every stage's outcome by key; stages finished earlier are checked, not redone."""
        if not storage.is_local:
            raise ValueError(
                f"the local backend writes to a folder on this machine, not {storage.url}; "
                "a storage URL needs a backend that runs stages elsewhere (--backend ray)"
            )
        out = storage.local_path()
        status = _StatusWriter(storage, board, parallel=config.parallel_runs, bar=progress)
        # The status file's time is the sitting's heartbeat (its wall time if it is
        # killed: learning.stage_times); stages that report nothing must not stop it.
        heartbeat = _Poller(status.flush)
        try:
            return self._run(stages, config, out, board, status, progress)
        finally:
            heartbeat.stop()
            status.flush(force=True)
            status.close()

    def _run(
        self,
        stages: list[Stage],
        config: ExperimentConfig,
        out: Path,
        board: StageBoard,
        status: _StatusWriter,
        progress: bool,
    ) -> dict[str, StageOutcome]:
        node = socket.gethostname()
        outcomes: dict[str, StageOutcome] = {}
        for stage in (s for s in stages if s.kind == "record"):
            board.started(stage.key, node)
            status.flush()
            outcomes[stage.key] = record_stage(
                stage.task,
                config,
                out,
                progress=progress,
                workers=config.record_workers,
                on_progress=status.progress(stage.key),
            )
            # "reused": every leg of the task was evaluated, nothing was recorded.
            state = "done" if "summary" in outcomes[stage.key] else "reused"
            board.update(stage.key, state=state, finished_at=time.time())
        legs = [s.leg for s in stages if s.kind == "train" and s.leg is not None]
        for leg, (evaluation, timings) in _run_legs(legs, config, out, progress, status).items():
            outcomes[f"train/{leg.tag}"] = {"timings_s": {}}
            outcomes[f"eval/{leg.tag}"] = {"timings_s": timings, "evaluation": evaluation}
        return outcomes


class _StatusWriter:
    """Writes the board to the status file at most once a second (progress is frequent),
    with the experiment's estimated time left (:mod:`learning.backends.eta`), and keeps
    the experiment's bar (stages done, the running ones' steps, the ETA) up to date."""

    def __init__(
        self, storage: Storage, board: StageBoard, parallel: int = 1, bar: bool = False
    ) -> None:
        from gelloforce.learning.backends.eta import EtaEstimator

        self.storage, self.board = storage, board
        self._written_at = 0.0
        # Flushed from the main thread, the leg watcher's and the heartbeat's.
        self._lock = threading.Lock()
        self.estimator = EtaEstimator(parallel)
        self._bar: ProgressBar | None = None
        if bar:
            from tqdm import tqdm

            # tqdm's own ETA counts stages as if they were alike; the postfix has the
            # one from the measured rates instead.
            self._bar = tqdm(
                total=len(board.snapshot()["stages"]),
                desc="experiment",
                bar_format="{desc}: {n}/{total} stages |{bar:20}| {elapsed} | {postfix}",
            )

    def flush(self, force: bool = False) -> None:
        with self._lock:
            self._flush(force)

    def _flush(self, force: bool) -> None:
        if force or time.monotonic() - self._written_at >= 1.0:
            snapshot = self.board.snapshot()
            estimate = self.estimator.update(snapshot["stages"])
            snapshot["eta"] = {
                "eta_s": estimate.eta_s,
                "text": estimate.text(),
                "stages_done": estimate.stages_done,
                "stages_total": estimate.stages_total,
                "running": estimate.running,
            }
            write_snapshot(self.storage, snapshot)
            self._written_at = time.monotonic()
            if self._bar is not None:
                self._bar.n = estimate.stages_done
                now = "; ".join(estimate.running) or "-"
                self._bar.set_postfix_str(f"now: {now} | {estimate.text()}", refresh=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def progress(self, key: str) -> ProgressFn:
        def report(step: int, total: int) -> None:
            self.board.progress(key, step, total)
            self.flush()

        return report


def _run_legs(
    legs: list[Leg], config: ExperimentConfig, out: Path, progress: bool, status: _StatusWriter
) -> dict[Leg, tuple[StoredEvaluation, dict[str, float]]]:
    """Every leg's evaluation and stage timings, ``config.parallel_runs`` legs at a time."""
    if config.parallel_runs <= 1 or len(legs) <= 1:
        return {leg: _leg_here(leg, config, out, progress, status) for leg in legs}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    workers = min(config.parallel_runs, len(legs))
    threads = max(1, (os.cpu_count() or 1) // workers)
    outcomes: dict[Leg, tuple[StoredEvaluation, dict[str, float]]] = {}
    context = multiprocessing.get_context("spawn")
    node = socket.gethostname()
    with ProcessPoolExecutor(
        workers, mp_context=context, initializer=_die_with_driver, initargs=(os.getpid(),)
    ) as pool:
        futures = {pool.submit(run_leg, leg, config, out, False, threads): leg for leg in legs}
        status.flush(force=True)
        # A pool says nothing about which leg started: each stage is "running" once its
        # progress file moves, with the steps it reports (legs waiting stay pending).
        watcher = _LegWatcher(legs, out, status, node)
        try:
            for future in as_completed(futures):
                leg = futures[future]
                outcomes[leg] = future.result()
                for kind in ("train", "eval"):
                    status.board.update(f"{kind}/{leg.tag}", state="done", node=node)
                status.flush()
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        finally:
            watcher.stop()
    return outcomes


class _LegWatcher(_Poller):
    """Follows the legs running in a pool through their progress files (once a second):
    a stage turns "running" when its file first has a record, and shows its steps; a
    training that wrote its ``done`` record is done. The pool's results mark the rest."""

    def __init__(self, legs: list[Leg], out: Path, status: _StatusWriter, node: str) -> None:
        def probe() -> None:
            board = status.board
            for leg in legs:
                for kind, path in leg_progress_files(leg, out).items():
                    key = f"{kind}/{leg.tag}"
                    if board.status(key).state == "done":
                        continue
                    record = last_progress(path)
                    if record is None:
                        continue
                    if board.status(key).state != "running":
                        board.started(key, node)
                    if kind == "train" and record.get("event") == "done":
                        board.update(key, state="done", finished_at=time.time())
                    elif "step" in record and "total_steps" in record:
                        board.progress(key, int(record["step"]), int(record["total_steps"]))
            status.flush()

        super().__init__(probe)


def _die_with_driver(driver_pid: int) -> None:
    """In a pool worker: SIGKILL when the experiment's process dies, however it dies. A
    worker outliving a killed driver would go on writing into a leg's folder that the
    next sitting removes or resumes."""
    die_with_parent(signal.SIGKILL, driver_pid)


def _leg_here(
    leg: Leg, config: ExperimentConfig, out: Path, progress: bool, status: _StatusWriter
) -> tuple[StoredEvaluation, dict[str, float]]:
    node = socket.gethostname()
    timings: dict[str, float] = {}
    for kind, stage_fn in (("train", train_stage), ("eval", eval_stage)):
        key = f"{kind}/{leg.tag}"
        status.board.started(key, node)
        status.flush(force=True)
        outcome = stage_fn(leg, config, out, progress=progress, on_progress=status.progress(key))
        timings.update(outcome["timings_s"])
        status.board.update(key, state="done", finished_at=time.time())
    return outcome["evaluation"], timings


def run_leg(
    leg: Leg, config: ExperimentConfig, out: Path, progress: bool, threads: int | None = None
) -> tuple[StoredEvaluation, dict[str, float]]:
    """Train (or resume), choose and evaluate one leg; a finished stage is not redone.

    Returns the evaluation (as stored in ``eval/``) and the wall time of each stage this
    call ran. A module-level function so a worker process can run it.
    """
    if threads:
        import torch

        torch.set_num_threads(threads)
    trained = train_stage(leg, config, out, progress=progress)
    evaluated = eval_stage(leg, config, out, progress=progress)
    return evaluated["evaluation"], {**trained["timings_s"], **evaluated["timings_s"]}
