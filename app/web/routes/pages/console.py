"""Experimenter console pages: studies, participants, the guided session, results."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

from fastapi import APIRouter, Request
from fastapi.responses import Response

from gelloforce.app.web.deps import CurrentUser, DbSession, Form, Id, State
from gelloforce.app.web.guided import ACTIONS, ActionInput, perform
from gelloforce.app.web.rig_limits import rig_limits
from gelloforce.app.web.routes.api.results import result_dict
from gelloforce.app.web.routes.api.studies import checked_study_spec, enroll, tlx_url
from gelloforce.app.web.routes.pages.common import (
    flash,
    form_float,
    form_int,
    form_str,
    redirect,
    render,
)
from gelloforce.app.web.schemas.studies import (
    ConditionCreate,
    DemographicsCreate,
    ParticipantCreate,
    StudyCreate,
)
from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S

if TYPE_CHECKING:
    from collections.abc import Mapping

    from sqlalchemy.orm import Session

    from gelloforce.app.web.state import AppState
    from gelloforce.studies.models import Participant
    from gelloforce.studies.schemas import Step

router = APIRouter(include_in_schema=False)

#: Where links were kept in the session cookie before issue 12 (F12); now only removed.
TLX_LINKS_KEY = "tlx_links"


def _pydantic_message(exc: Exception) -> str:
    from pydantic import ValidationError

    if isinstance(exc, ValidationError):
        return "; ".join(f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors())
    return str(exc)


@router.get("/")
def home(request: Request, user: CurrentUser, state: State) -> Response:
    return render(request, "home.html", {"health": state.rig.health()})


STUDY_FORM_FIELDS = (
    "name", "task", "protocol", "practice_duration_s", "tlx_timing",
    "a_label", "a_law", "a_kf", "a_comp", "b_label", "b_law", "b_kf", "b_comp",
)  # fmt: skip


def _studies_page(
    request: Request,
    db: Session,
    state: AppState,
    form: dict[str, str] | None = None,
    status_code: int = 200,
) -> Response:
    from gelloforce.studies import list_studies

    context = {
        "studies": list_studies(db),
        "limits": rig_limits(state),
        "form": form,
        "practice_default_s": DEFAULT_PRACTICE_DURATION_S,
    }
    return render(request, "studies.html", context, status_code=status_code)


@router.get("/studies")
def studies_page(request: Request, user: CurrentUser, db: DbSession, state: State) -> Response:
    return _studies_page(request, db, state)


def _form_kf(form: Mapping[str, object], key: str) -> float:
    """The k_f typed for condition ``key``. A blank one is 0 only for a law without a
    gain (``none``, which feeds nothing back); for a law with a gain it is refused, as a
    blank would otherwise run that law at k_f 0 (no force, ``none`` under another name)."""
    from gelloforce.control.feedback.registry import LAWS
    from gelloforce.studies.errors import StudyValidationError

    field = f"{key.lower()}_kf"
    value = form_float(form, field)
    if value is not None:
        return value
    law = form_str(form, f"{key.lower()}_law")
    spec = LAWS.get(law)
    if spec is None or not spec.has_gain:  # an unknown law is refused by its own check
        return 0.0
    raise StudyValidationError(
        f"condition {key}: k_f is blank; controller {law} has a force-feedback gain, so "
        "type the k_f it runs with (at 0 it would feed no force back, like none)"
    )


@router.post("/studies")
def create_study_form(
    request: Request, form: Form, user: CurrentUser, db: DbSession, state: State
) -> Response:
    from pydantic import ValidationError

    from gelloforce.studies import create_study
    from gelloforce.studies.errors import StudyError

    try:
        body = StudyCreate.model_validate(
            {
                "name": form_str(form, "name"),
                "task": form_str(form, "task", "nut_assembly"),
                "protocol": form_str(form, "protocol"),
                "practice_duration_s": form_float(
                    form, "practice_duration_s", DEFAULT_PRACTICE_DURATION_S
                ),
                "tlx_timing": form_str(form, "tlx_timing", "per_condition"),
                "condition_a": ConditionCreate.model_validate(
                    {
                        "blind_label": form_str(form, "a_label", "Controller A"),
                        "feedback_law": form_str(form, "a_law"),
                        "k_f": _form_kf(form, "A"),
                        "compensation": form_str(form, "a_comp") == "on",
                    }
                ),
                "condition_b": ConditionCreate.model_validate(
                    {
                        "blind_label": form_str(form, "b_label", "Controller B"),
                        "feedback_law": form_str(form, "b_law"),
                        "k_f": _form_kf(form, "B"),
                        "compensation": form_str(form, "b_comp") == "on",
                    }
                ),
            }
        )
        study = create_study(db, checked_study_spec(body, state))
    except (ValidationError, StudyError) as exc:
        db.rollback()
        # Re-render with what was typed (protocol text, practice time, ...), not a reset form.
        flash(request, f"study not created: {_pydantic_message(exc)}", "error")
        typed = {name: form_str(form, name) for name in STUDY_FORM_FIELDS}
        return _studies_page(request, db, state, form=typed, status_code=422)
    flash(request, f"study {study.name!r} created")
    return redirect(f"/studies/{study.id}")


@router.get("/studies/{study_id}")
def study_page(request: Request, study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    from gelloforce.studies import get_study, next_step

    study = get_study(db, study_id)
    rows = [(p, next_step(p)) for p in study.participants]
    done = sum(1 for _, step in rows if step.kind == "done")
    return render(request, "study.html", {"study": study, "rows": rows, "done": done})


@router.post("/studies/{study_id}/participants")
def enroll_form(
    request: Request, form: Form, study_id: Id, user: CurrentUser, db: DbSession
) -> Response:
    from pydantic import ValidationError

    from gelloforce.studies import get_study
    from gelloforce.studies.errors import StudyError

    study = get_study(db, study_id)
    try:
        body = ParticipantCreate(
            code=form_str(form, "code") or None,
            consent=form.get("consent") == "on",
            demographics=DemographicsCreate.model_validate(
                {
                    "age_years": form_int(form, "age_years"),
                    "gender": form_str(form, "gender") or None,
                    "robot_experience": form_str(form, "robot_experience") or None,
                    "teleoperation_experience": form_str(form, "teleoperation_experience") or None,
                }
            ),
        )
        participant = enroll(db, study, body)
    except (ValidationError, StudyError) as exc:
        flash(request, f"participant not enrolled: {_pydantic_message(exc)}", "error")
        return redirect(f"/studies/{study_id}")
    # Back to the study page, ready for the next enrolment; the row links to the session.
    flash(request, f"participant {participant.code} enrolled")
    return redirect(f"/studies/{study_id}")


@router.post("/participants/{participant_id}/withdraw")
def withdraw_form(
    request: Request, form: Form, participant_id: Id, user: CurrentUser, db: DbSession
) -> Response:
    from gelloforce.app.web.routes.api.studies import withdraw_participant
    from gelloforce.studies import get_participant_by_id
    from gelloforce.studies.errors import StudyError

    study_id = get_participant_by_id(db, participant_id).study_id
    try:
        participant = withdraw_participant(db, participant_id)
    except StudyError as exc:
        db.rollback()
        flash(request, str(exc), "error")
    else:
        flash(
            request,
            f"participant {participant.code} withdrawn: their data stay, out of the analysis; "
            "their allocation slot goes to the next enrolment",
        )
    return redirect(f"/studies/{study_id}")


@router.post("/participants/{participant_id}/delete")
def delete_form(
    request: Request, form: Form, participant_id: Id, user: CurrentUser, db: DbSession
) -> Response:
    from gelloforce.app.web.routes.api.studies import delete_participant_checked
    from gelloforce.studies import get_participant_by_id
    from gelloforce.studies.errors import StudyError

    study_id = get_participant_by_id(db, participant_id).study_id
    try:
        report = delete_participant_checked(
            db,
            participant_id,
            form_str(form, "confirm_code"),
            delete_files=form.get("delete_files") == "on",
        )
    except StudyError as exc:
        db.rollback()
        flash(request, f"not deleted: {exc}", "error")
    else:
        files = (
            f"; {len(report.files)} recording file(s) deleted"
            if report.files_deleted
            else f"; {len(report.files)} recording file(s) kept on disk"
        )
        flash(request, f"participant {report.code} deleted: every row about them{files}")
    return redirect(f"/studies/{study_id}")


def _qr_svg(url: str) -> str:
    """The link as an inline SVG QR code (no image file, no external service)."""
    import qrcode
    import qrcode.image.svg

    image = qrcode.make(url, image_factory=qrcode.image.svg.SvgPathImage, box_size=8)
    buf = io.BytesIO()
    image.save(buf)
    text = buf.getvalue().decode()
    return text[text.find("<svg") :]


def _local_only(url: str) -> bool:
    """Whether ``url`` names this computer itself (127.0.0.1, ::1, localhost), which the
    participant's phone cannot reach."""
    import ipaddress
    from urllib.parse import urlsplit

    host = (urlsplit(url).hostname or "").lower()
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _tlx_link_key(participant: Participant, step: Step) -> str:
    """One link per TLX step: the second step never shows the first (used) link."""
    return f"{participant.id}:{step.period}:{step.condition_key}"


@router.get("/participants/{participant_id}/session")
def session_page(
    request: Request, participant_id: Id, user: CurrentUser, db: DbSession, state: State
) -> Response:
    from gelloforce.studies import get_participant_by_id, next_step

    participant = get_participant_by_id(db, participant_id)
    step = next_step(participant)
    link = None
    # Cookies from before F12 carried every link; drop them (the links live on the server).
    request.session.pop(TLX_LINKS_KEY, None)
    key = _tlx_link_key(participant, step)
    state.tlx_links.drop_participant(participant.id, keep=key if step.kind == "tlx" else None)
    token = state.tlx_links.get(key)
    if step.kind == "tlx" and token:
        url = tlx_url(request, state, token)
        link = {"url": url, "qr_svg": _qr_svg(url), "local_only": _local_only(url)}
    context: dict[str, object] = {
        "participant": participant,
        "study": participant.study,
        "step": step,
        "link": link,
        "health": state.rig.health(),
        # This participant's rig actions (by id: codes repeat across studies).
        "rig_log": [e for e in state.rig_log if e.get("participant_id") == participant.id][-8:],
    }
    return render(request, "session.html", context)


@router.post("/participants/{participant_id}/session/{action}")
def session_action_form(
    request: Request,
    form: Form,
    participant_id: Id,
    action: str,
    user: CurrentUser,
    db: DbSession,
    state: State,
) -> Response:
    from gelloforce.studies import get_participant_by_id, next_step
    from gelloforce.studies.errors import StudyError

    participant = get_participant_by_id(db, participant_id)
    link_key = _tlx_link_key(participant, next_step(participant))
    success_text = form_str(form, "success")
    try:
        data = ActionInput(
            success={"yes": True, "no": False}.get(success_text),
            notes=form_str(form, "notes"),
            task_time_s=form_float(form, "task_time_s"),
            feedback=form_str(form, "feedback"),
            restart=form.get("restart") == "1",
        )
        if action not in ACTIONS:
            raise StudyError(f"unknown action {action!r}")
        result = perform(state, db, participant, action, data)
    except StudyError as exc:
        flash(request, str(exc), "error")
        return redirect(f"/participants/{participant_id}/session")
    if result.tlx_token:
        state.tlx_links.put(link_key, result.tlx_token)
    flash(request, result.message)
    return redirect(f"/participants/{participant_id}/session")


@router.get("/studies/{study_id}/results")
def results_page(request: Request, study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    from gelloforce.studies import analyze, get_study

    study = get_study(db, study_id)
    result = analyze(db, study)
    return render(request, "results.html", {"study": study, "result": result_dict(result)})
