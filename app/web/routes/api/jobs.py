"""Jobs: launch, list, follow (progress, log) and cancel training/eval/experiment processes."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from gelloforce.app.web.deps import CurrentUser, Id, State
from gelloforce.app.web.jobs import JOB_KINDS
from gelloforce.app.web.schemas.jobs import JobCreate, JobLog, JobProgress, JobPublic, JobStages

router = APIRouter(prefix="/api/jobs", tags=["jobs"])


@router.get("/kinds")
def list_kinds(user: CurrentUser) -> list[dict[str, object]]:
    """Each kind with the JSON schema of its parameters."""
    return [
        {"name": k.name, "title": k.title, "params_schema": k.params_model.model_json_schema()}
        for k in JOB_KINDS.values()
    ]


@router.get("", response_model=list[JobPublic])
def list_jobs(user: CurrentUser, state: State) -> list[JobPublic]:
    return [JobPublic.of(j) for j in state.jobs.list()]


@router.post("", response_model=JobPublic, status_code=201)
def create_job(body: JobCreate, user: CurrentUser, state: State) -> JobPublic:
    return JobPublic.of(state.jobs.submit(body.kind, body.params, user_id=user.id))


@router.get("/{job_id}", response_model=JobPublic)
def read_job(job_id: Id, user: CurrentUser, state: State) -> JobPublic:
    return JobPublic.of(state.jobs.get(job_id))


@router.get("/{job_id}/progress", response_model=JobProgress)
def read_progress(job_id: Id, user: CurrentUser, state: State) -> JobProgress:
    return JobProgress.model_validate(state.jobs.progress(job_id))


@router.get("/{job_id}/stages", response_model=JobStages)
def read_stages(job_id: Id, user: CurrentUser, state: State) -> JobStages:
    """An experiment's stages: each cell's stage, the node running it, its progress."""
    return JobStages.model_validate(state.jobs.stages(job_id))


@router.get("/{job_id}/log", response_model=JobLog)
def read_log(
    job_id: Id,
    user: CurrentUser,
    state: State,
    offset: Annotated[int, Query(ge=0, le=2**40)] = 0,
) -> JobLog:
    text, next_offset = state.jobs.read_log(job_id, offset)
    return JobLog(text=text, next_offset=next_offset)


@router.post("/{job_id}/cancel", response_model=JobPublic)
def cancel_job(job_id: Id, user: CurrentUser, state: State) -> JobPublic:
    return JobPublic.of(state.jobs.cancel(job_id))
