"""The body of one stage's Ray task, run on a worker: scratch, inputs, stage, publish.

Each attempt works in a fresh node-local scratch folder: it copies the stage's inputs
from the storage root, runs the same stage function as the local backend, and
publishes the outputs commit file last (:meth:`Storage.push`). So a retry after a lost
worker starts from clean inputs and never sees what the dead attempt half wrote; one
that finds the commit file (the dead attempt had published) runs nothing.
Everything the stage prints goes to the task's output (Ray forwards it to the driver)
and to ``logs/<stage>.log`` in the storage root; a stage that fails raises
:class:`StageFailed` with the end of that log, which Ray does not retry (only lost
workers are retried: ``retry_exceptions`` is off).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import tempfile
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TextIO

from gelloforce.learning.stages import Stage, is_done, run_stage, stored_outcome
from gelloforce.learning.storage import Storage

if TYPE_CHECKING:
    from types import ModuleType

    from ray import ObjectRef

    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.stages import StageOutcome

#: Lines of a failed stage's log quoted in its error.
LOG_TAIL_LINES = 30
SCRATCH_PREFIX = "gelloforce-stage-"


class StageFailed(RuntimeError):
    """A stage raised: which one, on which node, and the end of its log."""

    def __init__(self, key: str, node: str, log_tail: str, error: str) -> None:
        super().__init__(key, node, log_tail, error)
        self.key, self.node, self.log_tail, self.error = key, node, log_tail, error

    def __str__(self) -> str:
        return f"stage {self.key} failed on {self.node}: {self.error}\n{self.log_tail}"


class _RemoteMethod(Protocol):
    """A Ray actor's method: called through ``.remote``, it returns an object reference."""

    def remote(self, *args: object, **kwargs: object) -> ObjectRef[object]: ...


class BoardHandle(Protocol):
    """The :class:`~gelloforce.learning.backends.board.StageBoard` actor, as a stage
    task calls it (ray ships no types for actor handles)."""

    started: _RemoteMethod
    update: _RemoteMethod
    progress: _RemoteMethod


def log_name(stage: Stage) -> str:
    return f"logs/{stage.key.replace('/', '__')}.log"


def execute(
    stage: Stage, config: ExperimentConfig, storage_url: str, board: BoardHandle, *_upstream: object
) -> StageOutcome:
    """Run ``stage`` on this worker and publish its outputs; returns its outcome.

    ``_upstream`` are the outcomes of the stage it depends on: passed as object
    references, so Ray starts this task only once they exist, and not otherwise used.
    """
    import ray

    # The training stack before MuJoCo's EGL context (see stages.record_stage).
    import gelloforce.learning.train  # noqa: F401

    context = ray.get_runtime_context()
    node = _node_address(ray, context.get_node_id())
    node_id = context.get_node_id()[:8]
    where = f"{node} ({node_id})"
    ray.get(board.started.remote(stage.key, node, node_id))
    storage = Storage(storage_url)
    if is_done(stage, storage, config):
        # An earlier attempt published the outputs, then its worker was lost before Ray
        # heard back: the work is there, so this attempt only reports it.
        ray.get(board.update.remote(stage.key, run_s=0.0))
        return stored_outcome(stage, storage)
    resources = context.get_assigned_resources()  # type: ignore[no-untyped-call]
    threads = max(1, int(resources.get("CPU", 1)))
    device = "cuda" if resources.get("GPU", 0) > 0 else "cpu"

    def report(step: int, total: int) -> None:
        board.progress.remote(stage.key, step, total)

    log = io.StringIO()
    with _scratch() as scratch:
        try:
            with _tee(log):
                print(f"[{stage.key}] on {where}, {threads} thread(s), {device}", flush=True)
                for rel in stage.inputs():
                    storage.pull(rel, scratch / rel)
                start = time.perf_counter()
                outcome = run_stage(
                    stage, config, scratch, threads=threads, device=device, on_progress=report
                )
                run_s = time.perf_counter() - start
                for rel, commit in stage.outputs():
                    if (scratch / rel).exists():
                        storage.push(scratch / rel, rel, commit)
        except Exception as exc:  # any error: reported with its log, then re-raised
            log.write(traceback.format_exc())
            storage.write_text(log_name(stage), log.getvalue())
            tail = "\n".join(log.getvalue().splitlines()[-LOG_TAIL_LINES:])
            error = f"{type(exc).__name__}: {exc}"
            ray.get(board.update.remote(stage.key, state="failed", error=error))
            raise StageFailed(stage.key, where, tail, error) from exc
    storage.write_text(log_name(stage), log.getvalue())
    ray.get(board.update.remote(stage.key, run_s=run_s))
    return outcome


def _node_address(ray: ModuleType, node_id: str) -> str:
    """The address this node joined the cluster with (``ray start --node-ip-address``)."""
    for node in ray.nodes():
        if node.get("NodeID") == node_id:
            return str(node.get("NodeManagerAddress"))
    return str(ray.util.get_node_ip_address())


@contextlib.contextmanager
def _scratch() -> Iterator[Path]:
    """A fresh folder for one attempt, removed after it; leftovers of killed attempts
    (their process is gone) are removed by the next attempt on the node."""
    base = Path(tempfile.gettempdir())
    for old in base.glob(f"{SCRATCH_PREFIX}*"):
        pid = old.name[len(SCRATCH_PREFIX) :].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)
    path = Path(tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}{os.getpid()}-"))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Tee(io.TextIOBase):
    """Writes to the task's own stream and to the stage log."""

    def __init__(self, stream: TextIO, copy: io.StringIO) -> None:
        self._stream, self._copy = stream, copy

    def write(self, text: str) -> int:
        self._stream.write(text)
        self._copy.write(text)
        return len(text)

    def flush(self) -> None:
        self._stream.flush()


@contextlib.contextmanager
def _tee(copy: io.StringIO) -> Iterator[None]:
    with (
        contextlib.redirect_stdout(_Tee(sys.stdout, copy)),
        contextlib.redirect_stderr(_Tee(sys.stderr, copy)),
    ):
        yield
