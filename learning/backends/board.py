"""Where every stage of an experiment stands: state, node, attempt, progress.

One :class:`StageBoard` per experiment. The local backend updates it in its own
process; the Ray backend runs the same class as an actor on the driver's node, which
the stage tasks tell when they start (on which node, which attempt), how far they are,
and when they end. The driver writes its snapshot to ``experiment_stages.json`` in the
storage root, which the web app's job page shows (each cell's stage, node, progress).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, NotRequired, TypedDict

if TYPE_CHECKING:
    from gelloforce.learning.stages import Stage
    from gelloforce.learning.storage import Storage

#: The status file beside the experiment's report.
STAGES_FILE = "experiment_stages.json"

#: A stage's states. ``reused``: finished by an earlier call (resume); ``blocked``: the
#: stage it depends on failed, so it never ran.
STATES = ("pending", "running", "done", "reused", "failed", "blocked", "cancelled")
FINAL_STATES = STATES[2:]


class StatusRecord(TypedDict):
    """A :class:`StageStatus` as the snapshot holds it (its fields, by name)."""

    key: str
    kind: str
    cell: str
    state: str
    node: str | None
    node_id: str | None
    attempt: int
    step: int | None
    total: int | None
    started_at: float | None
    ready_at: float | None
    finished_at: float | None
    run_s: float | None
    error: str | None


class EtaRecord(TypedDict):
    """The local backend's estimate of the time left (:mod:`learning.backends.eta`)."""

    eta_s: float | None
    text: str
    stages_done: int
    stages_total: int
    running: list[str]


class BoardSnapshot(TypedDict):
    """The board as ``experiment_stages.json`` holds it."""

    backend: str
    updated_at: float
    sitting_started_at: NotRequired[float]
    """When this call of the experiment began (``learning.stage_times``: its wall time)."""
    stages: list[StatusRecord]
    eta: NotRequired[EtaRecord]


@dataclass
class StageStatus:
    """One stage's line on the board."""

    key: str
    kind: str
    cell: str
    state: str = "pending"
    node: str | None = None
    """Address of the node running (or that ran) the stage."""
    node_id: str | None = None
    """The start of the Ray node id (several nodes of one machine share an address)."""
    attempt: int = 0
    """1 on the first start; more when a lost worker made Ray retry it."""
    step: int | None = None
    total: int | None = None
    started_at: float | None = None
    ready_at: float | None = None
    """When its inputs existed (its dependency finished, or it was submitted)."""
    finished_at: float | None = None
    """When the scheduler saw it end (the driver's clock, like ``ready_at``)."""
    run_s: float | None = None
    """Seconds the stage's own work took inside the task (no transfers, no queueing)."""
    error: str | None = None


def _record(status: StageStatus) -> StatusRecord:
    """The fields by name, as ``dataclasses.asdict`` gives them (all are scalars)."""
    return {
        "key": status.key,
        "kind": status.kind,
        "cell": status.cell,
        "state": status.state,
        "node": status.node,
        "node_id": status.node_id,
        "attempt": status.attempt,
        "step": status.step,
        "total": status.total,
        "started_at": status.started_at,
        "ready_at": status.ready_at,
        "finished_at": status.finished_at,
        "run_s": status.run_s,
        "error": status.error,
    }


class StageBoard:
    """The states of an experiment's stages; every method is cheap (called per progress)."""

    def __init__(self, stages: list[Stage], backend: str) -> None:
        self.backend = backend
        self.started_at = time.time()
        self._stages = {s.key: StageStatus(s.key, s.kind, s.cell) for s in stages}
        self._version = 0

    def update(self, key: str, **fields: object) -> None:
        status = self._stages[key]
        for name, value in fields.items():
            if not hasattr(status, name):
                raise AttributeError(f"StageStatus has no field {name!r}")
            setattr(status, name, value)
        self._version += 1

    def started(self, key: str, node: str, node_id: str | None = None) -> int:
        """A stage (or a retry of it) began on ``node``; returns its attempt number."""
        status = self._stages[key]
        self.update(
            key,
            state="running",
            node=node,
            node_id=node_id,
            attempt=status.attempt + 1,
            started_at=time.time(),
            step=None,
            total=None,
        )
        return status.attempt

    def progress(self, key: str, step: int, total: int) -> None:
        self.update(key, step=step, total=total)

    def version(self) -> int:
        """Grows with every change: the driver rewrites the file only when it moved."""
        return self._version

    def status(self, key: str) -> StageStatus:
        return self._stages[key]

    def mirror(self, snapshot: BoardSnapshot) -> None:
        """Take every stage's status from another board's snapshot (the Ray actor's)."""
        for fields in snapshot["stages"]:
            self._stages[fields["key"]] = StageStatus(**fields)
        self._version += 1

    def snapshot(self) -> BoardSnapshot:
        return {
            "backend": self.backend,
            "updated_at": time.time(),
            "sitting_started_at": self.started_at,
            "stages": [_record(s) for s in self._stages.values()],
        }


def write_snapshot(storage: Storage, snapshot: BoardSnapshot) -> None:
    """Replace the status file in one move (the web app reads it while it changes)."""
    storage.write_text(STAGES_FILE, json.dumps(snapshot, indent=1))
