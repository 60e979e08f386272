"""Jobs as the API takes and shows them."""

from __future__ import annotations

import json
from datetime import datetime
from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:
    from gelloforce.app.web.models import Job


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: str = Field(min_length=1, max_length=32, description="train, eval or experiment")
    params: dict[str, object] = Field(default_factory=dict)


class JobPublic(BaseModel):
    id: int
    kind: str
    params: dict[str, object]
    argv: list[str]
    status: str
    pid: int | None
    exit_code: int | None
    reason: str
    created_at: datetime
    started_at: datetime | None
    ended_at: datetime | None

    @classmethod
    def of(cls, job: Job) -> JobPublic:
        return cls(
            id=job.id,
            kind=job.kind,
            params=json.loads(job.params_json),
            argv=json.loads(job.argv_json or "[]"),
            status=job.status,
            pid=job.pid,
            exit_code=job.exit_code,
            reason=job.reason,
            created_at=job.created_at,
            started_at=job.started_at,
            ended_at=job.ended_at,
        )


class JobProgress(BaseModel):
    step: float | None
    total_steps: float | None
    loss: float | None
    val_loss: float | None
    eta_s: float | None
    #: An evaluation's rollouts finished so far, of how many, and its successes
    #: (None for other jobs).
    rollouts_done: int | None = None
    rollouts_total: int | None = None
    successes: int | None = None
    points: int
    history: list[dict[str, object]]


class JobStage(BaseModel):
    """One stage of an experiment job (learning/backends/board.py's StageStatus)."""

    key: str
    kind: str
    cell: str
    state: str
    node: str | None = None
    node_id: str | None = None
    attempt: int = 0
    step: int | None = None
    total: int | None = None
    error: str | None = None


class JobStages(BaseModel):
    backend: str | None
    stages: list[JobStage]
    eta: str | None = None
    """The experiment's time left in words (learning/backends/eta.py), when known."""


class JobLog(BaseModel):
    text: str
    next_offset: int
