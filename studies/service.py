"""Studies and participants: create, list, enrol (concealed allocation), withdraw, delete.

Every public function is one unit of work: it validates first, then writes and commits,
and rolls back on any failure, so a refused call leaves the database as it was. The
callers (CLI, web routes) own the :class:`~sqlalchemy.orm.Session`.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gelloforce.studies._tx import checkpoint_wal, commit
from gelloforce.studies.allocation import generate_block
from gelloforce.studies.errors import NotFoundError, StudyValidationError
from gelloforce.studies.models import (
    AllocationSlot,
    Condition,
    ConditionSession,
    Demographics,
    Participant,
    Recording,
    Study,
    utcnow,
)
from gelloforce.studies.schemas import DemographicsSpec, StudySpec, validate_participant_code

_CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"  # no 0/O, 1/I: codes are read aloud


def create_study(session: Session, spec: StudySpec) -> Study:
    """Create a study with its two conditions; draws and stores a seed if none is given."""
    if session.scalar(select(Study.id).where(Study.name == spec.name)) is not None:
        raise StudyValidationError(f"a study named {spec.name!r} already exists")
    seed = spec.allocation_seed if spec.allocation_seed is not None else secrets.randbelow(2**63)
    study = Study(
        name=spec.name,
        protocol=spec.protocol,
        task=spec.task,
        practice_duration_s=float(spec.practice_duration_s),
        tlx_timing=spec.tlx_timing,
        block_size=spec.block_size,
        allocation_seed=seed,
        created_at=utcnow(),
        conditions=[
            Condition(
                key=c.key,
                blind_label=c.blind_label,
                feedback_law=c.feedback_law,
                k_f=float(c.k_f),
                compensation=bool(c.compensation),
            )
            for c in sorted(spec.conditions, key=lambda c: c.key)
        ],
    )
    session.add(study)
    commit(session, f"could not create study {spec.name!r}")
    return study


def list_studies(session: Session) -> list[Study]:
    """All studies, oldest first."""
    return list(session.scalars(select(Study).order_by(Study.id)))


def get_study(session: Session, name_or_id: str | int) -> Study:
    """A study by id or by name."""
    study = None
    if isinstance(name_or_id, int) or str(name_or_id).isdigit():
        study = session.get(Study, int(name_or_id))
    if study is None:
        study = session.scalar(select(Study).where(Study.name == str(name_or_id)))
    if study is None:
        raise NotFoundError(f"no study {name_or_id!r}")
    return study


def get_participant(session: Session, study: Study, code: str) -> Participant:
    """A participant of ``study`` by pseudonymous code."""
    participant = session.scalar(
        select(Participant).where(Participant.study_id == study.id, Participant.code == code)
    )
    if participant is None:
        raise NotFoundError(f"study {study.name!r} has no participant {code!r}")
    return participant


def get_participant_by_id(session: Session, participant_id: int) -> Participant:
    """A participant by primary key (the web app's routes use ids)."""
    participant = session.get(Participant, participant_id)
    if participant is None:
        raise NotFoundError(f"no participant with id {participant_id}")
    return participant


def enroll_participant(
    session: Session,
    study: Study,
    code: str | None = None,
    *,
    consent_at: datetime | None = None,
    demographics: DemographicsSpec | None = None,
) -> Participant:
    """Enrol a participant and fix their sequence ("AB"/"BA") from the allocation table.

    The slot is taken in the same transaction as the participant is created, under the
    SQLite write lock (``BEGIN IMMEDIATE``), so two experimenters enrolling at once never
    get the same slot. A slot released by a withdrawal is refilled first, with its
    sequence, which keeps the blocks balanced; otherwise the next never-used slot is
    taken, and a new block is generated from the seed when the table runs out.

    Args:
        code: pseudonymous code; None draws a random one like "P-7KQ2XM".
        consent_at: when informed consent was given, if already (else see
            :func:`record_consent`).
    """
    if code is not None:
        validate_participant_code(code)
        if _code_taken(session, study, code):
            raise StudyValidationError(
                f"participant code {code!r} is already used in study {study.name!r}"
            )
    else:
        code = _fresh_code(session, study)
    try:
        slot = _take_slot(session, study)
        participant = Participant(
            study_id=study.id,
            code=code,
            slot_id=slot.id,
            sequence=slot.sequence,
            enrolled_at=utcnow(),
            consent_at=consent_at,
            withdrawn=False,
        )
        if demographics is not None:
            participant.demographics = Demographics(
                age_years=demographics.age_years,
                gender=demographics.gender,
                robot_experience=demographics.robot_experience,
                teleoperation_experience=demographics.teleoperation_experience,
            )
        by_key = {c.key: c for c in study.conditions}
        participant.sessions = [
            ConditionSession(condition_id=by_key[key].id, period=period, notes="")
            for period, key in enumerate(slot.sequence, start=1)
        ]
        session.add(participant)
        commit(session, f"could not enrol {code!r}")
    except Exception:
        session.rollback()
        raise
    return participant


def record_consent(
    session: Session, participant: Participant, at: datetime | None = None
) -> Participant:
    """Record informed consent (the first step of the guided session)."""
    if participant.withdrawn:
        raise StudyValidationError(f"participant {participant.code} has withdrawn")
    participant.consent_at = at or utcnow()
    commit(session, "could not record consent")
    return participant


def withdraw(session: Session, participant: Participant, *, refill: bool = True) -> Participant:
    """Mark a participant withdrawn; their data stay but leave analysis and export.

    Args:
        refill: release the allocation slot so the next enrolment gets the same sequence
            (keeps AB/BA balanced). False keeps the slot taken.
    """
    if participant.withdrawn:
        raise StudyValidationError(f"participant {participant.code} has already withdrawn")
    participant.withdrawn = True
    participant.withdrawn_at = utcnow()
    if refill and participant.slot_id is not None:
        slot = session.get(AllocationSlot, participant.slot_id)
        if slot is not None and slot.status == "taken":
            slot.status = "released"
    commit(session, "could not withdraw")
    return participant


@dataclass(frozen=True)
class DeletionReport:
    """What :func:`delete_participant` removed."""

    code: str
    files: tuple[Path, ...]
    """Episode and telemetry files that were linked to the person."""
    files_deleted: bool


def delete_participant(
    session: Session, participant: Participant, *, delete_files: bool = False
) -> DeletionReport:
    """Delete a participant on request: every row about them, optionally their recordings.

    Demographics, consent, sessions, outcomes, recording links, TLX answers, pairwise
    choices, feedback and tokens go by ``ON DELETE CASCADE``. The allocation slot stays
    (it names nobody) and is released if they held it. SQLite runs with
    ``secure_delete`` and the WAL is checkpointed afterwards, so the deleted values are
    not left readable in the database file either.

    Args:
        delete_files: also delete the linked episode/telemetry files from disk.
    """
    code = participant.code
    files = tuple(
        Path(p)
        for p in session.scalars(
            select(Recording.path)
            .join(ConditionSession, Recording.session_id == ConditionSession.id)
            .where(ConditionSession.participant_id == participant.id)
        )
    )
    if participant.slot_id is not None and not participant.withdrawn:
        slot = session.get(AllocationSlot, participant.slot_id)
        if slot is not None and slot.status == "taken":
            slot.status = "released"
    session.delete(participant)
    commit(session, f"could not delete {code!r}")
    checkpoint_wal(session)
    if delete_files:
        for path in files:
            path.unlink(missing_ok=True)
    return DeletionReport(code=code, files=files, files_deleted=delete_files)


def allocation_table(session: Session, study: Study) -> list[AllocationSlot]:
    """The concealed allocation table, for an audit after the study (never shown before)."""
    return list(
        session.scalars(
            select(AllocationSlot)
            .where(AllocationSlot.study_id == study.id)
            .order_by(AllocationSlot.position)
        )
    )


def _take_slot(session: Session, study: Study) -> AllocationSlot:
    base = select(AllocationSlot).where(AllocationSlot.study_id == study.id)
    slot = session.scalar(
        base.where(AllocationSlot.status == "released").order_by(AllocationSlot.position).limit(1)
    )
    if slot is None:
        slot = session.scalar(
            base.where(AllocationSlot.status == "open").order_by(AllocationSlot.position).limit(1)
        )
    if slot is None:
        slot = _extend_table(session, study)
    slot.status = "taken"
    return slot


def _extend_table(session: Session, study: Study) -> AllocationSlot:
    """Generate the next whole block from the seed (blocks are never generated partially)."""
    last = session.scalar(
        select(func.max(AllocationSlot.position)).where(AllocationSlot.study_id == study.id)
    )
    position = 0 if last is None else last + 1
    block_index = position // study.block_size
    new = [
        AllocationSlot(
            study_id=study.id,
            position=position + i,
            block_index=block_index,
            sequence=seq,
            status="open",
        )
        for i, seq in enumerate(
            generate_block(study.allocation_seed, block_index, study.block_size)
        )
    ]
    session.add_all(new)
    session.flush()
    return new[0]


def _code_taken(session: Session, study: Study, code: str) -> bool:
    return (
        session.scalar(
            select(Participant.id).where(Participant.study_id == study.id, Participant.code == code)
        )
        is not None
    )


def _fresh_code(session: Session, study: Study) -> str:
    while True:
        code = "P-" + "".join(secrets.choice(_CODE_ALPHABET) for _ in range(6))
        if not _code_taken(session, study, code):
            return code
