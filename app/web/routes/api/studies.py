"""Studies and participants: create, list, enrol, follow and drive the guided session."""

from __future__ import annotations

from typing import TYPE_CHECKING

from fastapi import APIRouter, Request

from gelloforce.app.web.deps import CurrentUser, DbSession, Id, State
from gelloforce.app.web.guided import ActionInput, perform
from gelloforce.app.web.schemas.studies import (
    ActionPublic,
    ParticipantCreate,
    ParticipantDeleted,
    ParticipantPublic,
    SessionAction,
    StepPublic,
    StudyCreate,
    StudyPublic,
)

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from gelloforce.app.web.state import AppState
    from gelloforce.studies.models import Participant, Study
    from gelloforce.studies.schemas import Step, StudySpec
    from gelloforce.studies.service import DeletionReport

router = APIRouter(prefix="/api", tags=["studies"])


def step_public(step: Step) -> StepPublic:
    return StepPublic(
        kind=step.kind,
        period=step.period,
        condition_label=step.condition_label,
        in_progress=step.in_progress,
        remaining_s=step.remaining_s,
        interrupted=step.interrupted,
        description=step.describe(),
    )


def participant_public(p: Participant) -> ParticipantPublic:
    from gelloforce.studies import next_step

    return ParticipantPublic(
        id=p.id,
        study_id=p.study_id,
        code=p.code,
        enrolled_at=p.enrolled_at,
        consent_at=p.consent_at,
        withdrawn=p.withdrawn,
        next_step=step_public(next_step(p)),
    )


def study_spec(body: StudyCreate) -> StudySpec:
    """Turn the API schema into the library's validated spec (its rules run in __post_init__)."""
    from gelloforce.studies import ConditionSpec, StudySpec

    a, b = (
        ConditionSpec(
            key=key,
            blind_label=c.blind_label,
            feedback_law=c.feedback_law,
            k_f=c.k_f,
            compensation=c.compensation,
        )
        for key, c in (("A", body.condition_a), ("B", body.condition_b))
    )
    conditions = (a, b)
    return StudySpec(
        name=body.name,
        task=body.task,
        conditions=conditions,
        protocol=body.protocol,
        practice_duration_s=body.practice_duration_s,
        tlx_timing=body.tlx_timing,
        block_size=body.block_size,
        allocation_seed=body.allocation_seed,
    )


def checked_study_spec(body: StudyCreate, state: AppState) -> StudySpec:
    """The spec, with every condition checked against the rig's k_f limits (422 naming them)."""
    from gelloforce.app.web.rig_limits import rig_limits

    spec = study_spec(body)
    rig_limits(state).check_conditions(spec.conditions)
    return spec


def enroll(db: Session, study: Study, body: ParticipantCreate) -> Participant:
    from gelloforce.studies import DemographicsSpec, enroll_participant
    from gelloforce.studies.models import utcnow

    demo = DemographicsSpec(**body.demographics.model_dump())
    return enroll_participant(
        db, study, body.code, consent_at=utcnow() if body.consent else None, demographics=demo
    )


@router.get("/studies", response_model=list[StudyPublic])
def list_studies(user: CurrentUser, db: DbSession) -> list[StudyPublic]:
    from gelloforce.studies import list_studies as _list

    return [StudyPublic.model_validate(s) for s in _list(db)]


@router.post("/studies", response_model=StudyPublic, status_code=201)
def create_study(body: StudyCreate, user: CurrentUser, db: DbSession, state: State) -> StudyPublic:
    """Create a study; a condition the rig would refuse (k_f beyond its limits) is a 422."""
    from gelloforce.studies import create_study as _create

    return StudyPublic.model_validate(_create(db, checked_study_spec(body, state)))


@router.get("/studies/{study_id}", response_model=StudyPublic)
def read_study(study_id: Id, user: CurrentUser, db: DbSession) -> StudyPublic:
    from gelloforce.studies import get_study

    return StudyPublic.model_validate(get_study(db, study_id))


@router.get("/studies/{study_id}/participants", response_model=list[ParticipantPublic])
def list_participants(study_id: Id, user: CurrentUser, db: DbSession) -> list[ParticipantPublic]:
    from gelloforce.studies import get_study

    return [participant_public(p) for p in get_study(db, study_id).participants]


@router.post("/studies/{study_id}/participants", response_model=ParticipantPublic, status_code=201)
def create_participant(
    study_id: Id, body: ParticipantCreate, user: CurrentUser, db: DbSession
) -> ParticipantPublic:
    from gelloforce.studies import get_study

    return participant_public(enroll(db, get_study(db, study_id), body))


@router.get("/participants/{participant_id}", response_model=ParticipantPublic)
def read_participant(participant_id: Id, user: CurrentUser, db: DbSession) -> ParticipantPublic:
    from gelloforce.studies import get_participant_by_id

    return participant_public(get_participant_by_id(db, participant_id))


def _refuse_during_own_step(db: Session, participant: Participant, what: str) -> None:
    """Withdrawal and deletion wait until the participant's practice or trial has ended
    (or was interrupted): its episode is still being recorded on the rig."""
    from gelloforce.studies import steps_in_progress
    from gelloforce.studies.errors import StepOrderError

    for other, step in steps_in_progress(db):
        if other.id == participant.id:
            raise StepOrderError(
                f"cannot {what} {participant.code}: their {step.kind} with "
                f"{step.condition_label} is in progress; end it first"
            )


def withdraw_participant(db: Session, participant_id: int, refill: bool = True) -> Participant:
    from gelloforce.studies import get_participant_by_id
    from gelloforce.studies.service import withdraw

    participant = get_participant_by_id(db, participant_id)
    _refuse_during_own_step(db, participant, "withdraw")
    return withdraw(db, participant, refill=refill)


def delete_participant_checked(
    db: Session, participant_id: int, code: str, delete_files: bool = False
) -> DeletionReport:
    """Delete after the caller has typed the participant's code (no id typo deletes
    someone else); returns the library's :class:`DeletionReport`."""
    from gelloforce.studies import get_participant_by_id
    from gelloforce.studies.errors import StudyValidationError
    from gelloforce.studies.service import delete_participant

    participant = get_participant_by_id(db, participant_id)
    if code != participant.code:
        raise StudyValidationError(
            f"to delete participant {participant.code}, confirm with their code (got {code[:40]!r})"
        )
    _refuse_during_own_step(db, participant, "delete")
    return delete_participant(db, participant, delete_files=delete_files)


@router.post("/participants/{participant_id}/withdraw", response_model=ParticipantPublic)
def withdraw_route(
    participant_id: Id, user: CurrentUser, db: DbSession, refill: bool = True
) -> ParticipantPublic:
    """Mark the participant withdrawn: their data stay but leave analysis and export;
    ``refill`` releases their allocation slot for the next enrolment (keeps AB/BA
    balanced). Refused (409) while their practice or trial is in progress."""
    return participant_public(withdraw_participant(db, participant_id, refill))


@router.delete("/participants/{participant_id}", response_model=ParticipantDeleted)
def delete_route(
    participant_id: Id,
    code: str,
    user: CurrentUser,
    db: DbSession,
    delete_files: bool = False,
) -> ParticipantDeleted:
    """Delete every row about the participant (on their request), and with
    ``delete_files`` their recordings; ``code`` must be the participant's code."""
    report = delete_participant_checked(db, participant_id, code, delete_files)
    return ParticipantDeleted(
        code=report.code, files=len(report.files), files_deleted=report.files_deleted
    )


@router.post("/participants/{participant_id}/actions/{action}", response_model=ActionPublic)
def session_action(
    participant_id: Id,
    action: str,
    body: SessionAction,
    request: Request,
    user: CurrentUser,
    db: DbSession,
    state: State,
) -> ActionPublic:
    """One step of the guided session (consent, start_practice, ..., tlx_link, feedback)."""
    from gelloforce.studies import get_participant_by_id, next_step

    participant = get_participant_by_id(db, participant_id)
    result = perform(state, db, participant, action, ActionInput(**body.model_dump()))
    db.refresh(participant)
    url = tlx_url(request, state, result.tlx_token) if result.tlx_token else None
    return ActionPublic(
        message=result.message, tlx_url=url, next_step=step_public(next_step(participant))
    )


def tlx_url(request: Request, state: AppState, token: str) -> str:
    """The participant link; ``public_base_url`` lets a phone on the LAN reach it."""
    base = state.settings.public_base_url or str(request.base_url)
    return f"{base.rstrip('/')}/tlx/{token}"
