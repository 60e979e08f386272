"""The Ray backend: every stage a Ray task with declared resources, on any cluster.

Ray is the engine (``pip install 'gelloforce[ray]'``); gelloforce adds no scheduler of
its own. Each stage (:mod:`gelloforce.learning.stages`) becomes one task: recordings
and rollouts ask for CPUs, training for a GPU when the cluster has one. A stage's
dependency is passed to it as the object reference of the stage it reads from, so Ray
starts it when that one has finished; the driver only waits for results. Ray retries
a task whose worker or node was lost (``max_retries``), never one that raised;
cancelling (Ctrl-C, SIGTERM from the web app) cancels every task of the experiment.
Stage states go to a :class:`StageBoard` actor on the driver's node, whose snapshot the
driver writes to the storage root for the web app's job page.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gelloforce.learning.backends.board import FINAL_STATES, StageBoard, write_snapshot
from gelloforce.learning.stages import Stage, is_done, stored_outcome

if TYPE_CHECKING:
    from types import ModuleType

    from ray import ObjectRef

    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.progress import ProgressBar
    from gelloforce.learning.stages import StageOutcome
    from gelloforce.learning.storage import Storage

#: Environment the workers need that a driver may have set (offscreen MuJoCo rendering).
PASSED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "LP_NUM_THREADS")
#: Seconds between rewrites of an unchanged status file (storage may be remote).
HEARTBEAT_S = 10.0


class ExperimentError(RuntimeError):
    """Stages of the experiment failed or were lost; the message says which and why."""


@dataclass
class RayBackend:
    """Schedules an experiment's stages as tasks on a Ray cluster."""

    address: str | None = None
    """``host:port`` of the cluster's head (``ray start --head``), ``auto``, or None:
    ``RAY_ADDRESS``, else a cluster started on this machine, else a new one-machine one."""
    max_retries: int = 2
    """Times Ray reruns a stage whose worker or node died (not one that raised)."""
    cpus_per_stage: float = 1.0
    train_gpus: float | None = None
    """GPUs a training stage asks for; None: 1 when the cluster has a GPU, else 0."""
    name: str = "ray"

    def __post_init__(self) -> None:
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")
        if self.cpus_per_stage <= 0:
            raise ValueError(f"cpus_per_stage must be > 0, got {self.cpus_per_stage}")
        if self.train_gpus is not None and self.train_gpus < 0:
            raise ValueError(f"train_gpus must be >= 0, got {self.train_gpus}")
        if self.address is not None and not self.address.strip():
            raise ValueError("the Ray address is empty")

    def run(
        self,
        stages: list[Stage],
        config: ExperimentConfig,
        storage: Storage,
        board: StageBoard,
        progress: bool,
    ) -> dict[str, StageOutcome]:
        """Every stage's outcome by key; finished stages are read back, not rerun."""
        ray = _import_ray()
        connected_here = _connect(ray, self.address)
        try:
            with _sigterm_interrupts():
                return _Run(ray, self, stages, config, storage, board, progress).wait()
        finally:
            if connected_here:
                ray.shutdown()

    def options(self, ray: ModuleType, stage: Stage) -> dict[str, object]:
        """The Ray task options of ``stage``: its resources and retry policy."""
        gpus = 0.0
        if stage.kind == "train" and self.train_gpus is not None:
            gpus = self.train_gpus
        elif stage.kind == "train":
            gpus = 1.0 if ray.cluster_resources().get("GPU", 0) >= 1 else 0.0
        return {
            "num_cpus": self.cpus_per_stage,
            "num_gpus": gpus,
            "max_retries": self.max_retries,
            "retry_exceptions": False,
            "name": stage.key,
        }


class _Run:
    """One call's submissions, and the loop that waits for them and keeps the board."""

    def __init__(
        self,
        ray: ModuleType,
        backend: RayBackend,
        stages: list[Stage],
        config: ExperimentConfig,
        storage: Storage,
        board: StageBoard,
        progress: bool,
    ) -> None:
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        from gelloforce.learning.backends.ray_stage import execute

        self.ray, self.storage, self.board = ray, storage, board
        self.outcomes: dict[str, StageOutcome] = {}
        self.failures: dict[str, str] = {}
        here = ray.get_runtime_context().get_node_id()
        # On the driver's node: the board lives and dies with the experiment's driver.
        self.actor = (
            ray.remote(StageBoard)
            .options(
                num_cpus=0,
                scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=False),
            )
            .remote(stages, board.backend)
        )
        task = ray.remote(execute)
        # Workers may see a different cwd: give them the root as an absolute path.
        url = str(storage.local_path().resolve()) if storage.is_local else storage.url
        self.pending: dict[ObjectRef[StageOutcome], Stage] = {}
        self.refs: dict[str, ObjectRef[StageOutcome]] = {}
        self.dependents: dict[str, list[str]] = {}
        submitted_at = time.time()
        for stage in stages:
            if is_done(stage, storage, config):
                self.outcomes[stage.key] = stored_outcome(stage, storage)
                self.actor.update.remote(stage.key, state="reused")
                continue
            upstream = [] if stage.kind == "record" else [stage.depends_on().key]
            upstream = [key for key in upstream if key in self.refs]
            for key in upstream:
                self.dependents.setdefault(key, []).append(stage.key)
            if not upstream:
                self.actor.update.remote(stage.key, ready_at=submitted_at)
            ref = task.options(**backend.options(ray, stage)).remote(
                stage, config, url, self.actor, *[self.refs[key] for key in upstream]
            )
            self.refs[stage.key] = ref
            self.pending[ref] = stage
        self._bar = _bar(len(self.pending), progress)
        self._written = -1
        self._due = 0.0

    def wait(self) -> dict[str, StageOutcome]:
        try:
            while self.pending:
                ready, _ = self.ray.wait(list(self.pending), num_returns=1, timeout=1.0)
                for ref in ready:
                    self._collect(ref)
                self._sync()
        except BaseException:
            self.cancel()
            raise
        finally:
            self._bar.close()
        self._sync(final=True)
        if self.failures:
            raise ExperimentError(
                f"{len(self.failures)} stage(s) did not finish:\n"
                + "\n".join(f"- {key}: {why}" for key, why in self.failures.items())
            )
        return self.outcomes

    def cancel(self) -> None:
        """Cancel every task still pending or running, and mark them on the board."""
        for ref, stage in self.pending.items():
            self.ray.cancel(ref, force=True)
            self.actor.update.remote(stage.key, state="cancelled")
        # Until they are gone: a cancelled task reports its end like any other.
        if self.pending:
            self.ray.wait(list(self.pending), num_returns=len(self.pending), timeout=30.0)
        self._sync(final=True)

    def _collect(self, ref: ObjectRef[StageOutcome]) -> None:
        from ray.exceptions import RayError, RayTaskError

        from gelloforce.learning.backends.ray_stage import StageFailed

        stage = self.pending.pop(ref)
        now = time.time()
        try:
            self.outcomes[stage.key] = self.ray.get(ref)
            self.actor.update.remote(stage.key, state="done", finished_at=now)
        except RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, StageFailed) and cause.key != stage.key:
                self.actor.update.remote(stage.key, state="blocked", error=f"{cause.key} failed")
            else:
                self.failures[stage.key] = str(cause or exc)
                self.actor.update.remote(stage.key, state="failed", finished_at=now)
        except RayError as exc:  # lost more often than max_retries, or cancelled
            self.failures[stage.key] = f"{type(exc).__name__}: {exc}"
            self.actor.update.remote(
                stage.key, state="failed", finished_at=now, error=type(exc).__name__
            )
        for key in self.dependents.get(stage.key, []):
            self.actor.update.remote(key, ready_at=now)
        self._bar.update(1)

    def _sync(self, final: bool = False) -> None:
        """Mirror the actor's board here and into the status file when it changed."""
        if final:
            # Every update sent so far has reached the actor before this answer.
            self.ray.get(self.actor.version.remote())
        snapshot = self.ray.get(self.actor.snapshot.remote())
        version = self.ray.get(self.actor.version.remote())
        # Unchanged boards are still rewritten now and then: the snapshot's time is the
        # sitting's heartbeat, its wall time if it is killed (learning.stage_times).
        if version == self._written and not final and time.monotonic() < self._due:
            return
        self.board.mirror(snapshot)
        if final:
            for status in snapshot["stages"]:
                if status["state"] not in FINAL_STATES:
                    self.board.update(status["key"], state="cancelled")
        write_snapshot(self.storage, self.board.snapshot())
        self._written = version
        self._due = time.monotonic() + HEARTBEAT_S


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM (the web app's cancel, a cluster's preemption) unwinds like Ctrl-C, so the
    driver cancels its tasks instead of dying with them running. Installed after
    ``ray.init``, which sets a handler of its own that just exits."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _bar(total: int, progress: bool) -> ProgressBar:
    from tqdm import tqdm

    return tqdm(total=total, desc="experiment stages", unit="stage", disable=not progress)


def _import_ray() -> ModuleType:
    try:
        import ray
    except ImportError:
        raise ExperimentError(
            "the Ray backend needs Ray: pip install 'gelloforce[ray]' on every node"
        ) from None
    return ray


def _connect(ray: ModuleType, address: str | None) -> bool:
    """Join the cluster; False when this process already had (its caller's) connection."""
    if ray.is_initialized():
        return False
    env = {name: os.environ[name] for name in PASSED_ENV if name in os.environ}
    kwargs: dict[str, object] = {
        "address": address,
        "runtime_env": {"env_vars": env} if env else None,
        "logging_level": "WARNING",
    }
    if address is None and "RAY_ADDRESS" not in os.environ:
        kwargs["include_dashboard"] = False
    try:
        ray.init(**kwargs)
    except ConnectionError as exc:
        raise ExperimentError(f"cannot reach the Ray cluster at {address}: {exc}") from None
    return True
