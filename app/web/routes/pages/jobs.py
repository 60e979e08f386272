"""Jobs pages: launch form, list, and one job's progress and log (filled by static/jobs.js)."""

from __future__ import annotations

import json
from urllib.parse import urlencode

from fastapi import APIRouter, Request
from fastapi.responses import Response

from gelloforce.app.web.deps import CurrentUser, Form, Id, State
from gelloforce.app.web.jobs import JOB_KINDS, JobParamsError
from gelloforce.app.web.routes.pages.common import flash, redirect, render

router = APIRouter(include_in_schema=False)


@router.get("/jobs")
def jobs_page(request: Request, user: CurrentUser, state: State) -> Response:
    kinds = [
        {"name": k.name, "title": k.title, "schema": k.params_model.model_json_schema()}
        for k in JOB_KINDS.values()
    ]
    # ?kind=train&train.data=episodes/operator pre-fills a form (the operator page links so).
    prefill = {k: v for k, v in request.query_params.items() if "." in k}
    context = {"jobs": state.jobs.list(), "kinds": kinds, "prefill": prefill}
    return render(request, "jobs.html", context)


@router.post("/jobs")
def launch_form(request: Request, form: Form, user: CurrentUser, state: State) -> Response:
    kind = str(form.get("kind", ""))
    params: dict[str, object] = {}
    job_kind = JOB_KINDS.get(kind)
    if job_kind is not None:
        for name in job_kind.params_model.model_fields:
            value = form.get(f"{kind}.{name}")
            if isinstance(value, str) and value.strip():
                params[name] = value.strip()  # pydantic's lax mode parses "3" as an int
    try:
        job = state.jobs.submit(kind, params, user_id=user.id)
    except JobParamsError as exc:
        flash(request, str(exc), "error")
        # Back to the same form with what was typed, not an emptied one on defaults.
        typed = urlencode({f"{kind}.{name}": value for name, value in params.items()})
        anchor = f"#launch-{kind}" if job_kind is not None else ""
        return redirect(f"/jobs?{typed}{anchor}" if typed else f"/jobs{anchor}")
    # The launch, not the status: the page shows the status live (a "running" banner
    # used to stay above a finished job).
    flash(request, f"job {job.id} ({job.kind}) launched")
    return redirect(f"/jobs/{job.id}")


@router.get("/jobs/{job_id}")
def job_page(request: Request, job_id: Id, user: CurrentUser, state: State) -> Response:
    job = state.jobs.get(job_id)
    return render(request, "job.html", {"job": job, "params": json.loads(job.params_json)})


@router.post("/jobs/{job_id}/cancel")
def cancel_form(request: Request, job_id: Id, user: CurrentUser, state: State) -> Response:
    from gelloforce.app.web.jobs.runner import JobStateError

    try:
        state.jobs.cancel(job_id)
        flash(request, f"job {job_id}: cancel requested")
    except JobStateError as exc:
        flash(request, str(exc), "error")
    return redirect(f"/jobs/{job_id}")
