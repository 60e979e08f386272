"""The guided session of one participant: practice and trial per condition, outcomes, next step.

All state lives in the database (timestamps on ``study_sessions``), so the web app or the
control process can crash and :func:`next_step` still says exactly where to resume:
consent -> practice 1 -> trial 1 -> outcome 1 -> [TLX 1] -> practice 2 -> trial 2 ->
outcome 2 -> TLX (2, or both at the end) -> feedback -> done.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from gelloforce.studies._tx import commit
from gelloforce.studies.errors import StepOrderError, StudyValidationError
from gelloforce.studies.models import Condition, ConditionSession, Participant, Recording, utcnow
from gelloforce.studies.schemas import Step

if TYPE_CHECKING:
    from typing import TypedDict, Unpack

    class _StepDetails(TypedDict, total=False):
        """The keyword fields of :class:`Step` that :func:`_step` passes on."""

        in_progress: bool
        remaining_s: float | None
        interrupted: str | None


#: "episode" is the measured trial; "practice" the free practice before it (kept apart so
#: the trial's outcome never labels the practice).
RECORDING_KINDS: tuple[str, ...] = ("episode", "practice", "telemetry")


def condition_of(participant: Participant, condition: Condition | str) -> Condition:
    """Resolve a condition object, key ("A") or blind label for this participant's study."""
    if isinstance(condition, Condition):
        if condition.study_id != participant.study_id:
            raise StudyValidationError(
                f"condition {condition.blind_label!r} belongs to another study than {participant.code}"
            )
        return condition
    return participant.study.condition(condition)


def session_of(participant: Participant, condition: Condition | str) -> ConditionSession:
    """The participant's session row for a condition."""
    cond = condition_of(participant, condition)
    for s in participant.sessions:
        if s.condition_id == cond.id:
            return s
    raise StudyValidationError(
        f"participant {participant.code} has no session for {cond.blind_label}"
    )


def next_step(participant: Participant, now: datetime | None = None) -> Step:
    """What the experimenter should do next with this participant (see module docstring)."""
    if participant.withdrawn:
        return Step("withdrawn")
    if participant.consent_at is None:
        return Step("consent")
    study = participant.study
    answered = {r.condition_id for r in participant.tlx_responses}
    for s in sorted(participant.sessions, key=lambda s: s.period):
        step = _session_step(s, study.practice_duration_s, now or utcnow())
        if step is not None:
            return step
        if study.tlx_timing == "per_condition" and s.condition_id not in answered:
            return _step("tlx", s)
    for s in sorted(participant.sessions, key=lambda s: s.period):
        if s.condition_id not in answered:
            return _step("tlx", s)
    if participant.feedback is None:
        return Step("feedback")
    return Step("done")


def _step(kind: str, s: ConditionSession, **kwargs: Unpack[_StepDetails]) -> Step:
    return Step(kind, s.period, s.condition.key, s.condition.blind_label, **kwargs)


def _session_step(s: ConditionSession, practice_s: float, now: datetime) -> Step | None:
    if s.practice_started_at is None:
        return _step("practice", s, remaining_s=practice_s)
    if s.practice_ended_at is None:
        elapsed = (now - s.practice_started_at).total_seconds()
        return _step(
            "practice",
            s,
            in_progress=True,
            remaining_s=max(0.0, practice_s - elapsed),
            interrupted=s.interrupted_reason,
        )
    if s.trial_started_at is None:
        return _step("trial", s)
    if s.trial_ended_at is None:
        return _step("trial", s, in_progress=True, interrupted=s.interrupted_reason)
    if s.success is None:
        return _step("outcome", s)
    return None


def _require(
    participant: Participant, s: ConditionSession, kind: str, *, in_progress: bool
) -> None:
    step = next_step(participant)
    if step.kind == kind and step.period == s.period and step.in_progress == in_progress:
        return
    action = f"{'end' if in_progress else 'start'} {kind} of period {s.period} ({s.condition.blind_label})"
    raise StepOrderError(f"cannot {action} for {participant.code}: next step is {step.describe()}")


def _start(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    kind: str,
    at: datetime | None,
    restart: bool,
) -> ConditionSession:
    """Start the practice or the trial (``kind``) of a condition, in the guided order."""
    s = session_of(participant, condition)
    started, ended = getattr(s, f"{kind}_started_at"), getattr(s, f"{kind}_ended_at")
    if not (restart and started is not None and ended is None):
        _require(participant, s, kind, in_progress=False)
    setattr(s, f"{kind}_started_at", at or utcnow())
    s.interrupted_reason = None
    commit(session, f"could not start {kind}")
    return s


def _end(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    kind: str,
    at: datetime | None,
) -> ConditionSession:
    s = session_of(participant, condition)
    _require(participant, s, kind, in_progress=True)
    if s.interrupted_reason:
        raise StepOrderError(
            f"the {kind} of period {s.period} ({s.condition.blind_label}) for {participant.code} "
            f"was interrupted ({s.interrupted_reason}); restart it"
        )
    ended = _not_before(at or utcnow(), getattr(s, f"{kind}_started_at"), f"{kind} end")
    setattr(s, f"{kind}_ended_at", ended)
    if kind == "trial" and s.trial_started_at is not None:
        s.task_time_s = (ended - s.trial_started_at).total_seconds()
    commit(session, f"could not end {kind}")
    return s


def start_practice(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    at: datetime | None = None,
    restart: bool = False,
) -> ConditionSession:
    """Start the free practice with a condition; ``restart`` begins an interrupted one anew."""
    return _start(session, participant, condition, "practice", at, restart)


def end_practice(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    at: datetime | None = None,
) -> ConditionSession:
    """End the practice (when the timer runs out, or earlier if the participant is ready)."""
    return _end(session, participant, condition, "practice", at)


def start_trial(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    at: datetime | None = None,
    restart: bool = False,
) -> ConditionSession:
    """Start the measured trial; ``restart`` begins an interrupted trial again from zero."""
    return _start(session, participant, condition, "trial", at, restart)


def end_trial(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    at: datetime | None = None,
) -> ConditionSession:
    """End the trial; the task time defaults to its duration (see :func:`record_outcome`)."""
    return _end(session, participant, condition, "trial", at)


#: Longest task time a trial's outcome may give (s): a day; 1e308 s was once accepted.
MAX_TASK_TIME_S = 86400.0


def record_outcome(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    success: bool,
    task_time_s: float | None = None,
    notes: str = "",
) -> ConditionSession:
    """Record (or correct) a trial's outcome: success, task time in seconds, experimenter notes."""
    s = session_of(participant, condition)
    if s.trial_ended_at is None:
        raise StepOrderError(
            f"cannot record the outcome of {s.condition.blind_label} for {participant.code}: "
            "the trial has not ended"
        )
    if not isinstance(success, bool):
        raise StudyValidationError(f"success must be true or false, got {success!r}")
    if task_time_s is not None and not (
        math.isfinite(task_time_s) and 0 <= task_time_s <= MAX_TASK_TIME_S
    ):
        raise StudyValidationError(
            f"task time must be between 0 and {MAX_TASK_TIME_S:g} s (a day), got {task_time_s:g}"
        )
    s.success = success
    if task_time_s is not None:
        s.task_time_s = float(task_time_s)
    s.notes = notes
    commit(session, "could not record outcome")
    return s


def interrupt_step(session: Session, participant: Participant, reason: str) -> Step | None:
    """Mark the participant's practice or trial in progress as interrupted; returns that step.

    Used when the step can no longer go on as allocated (the rig came back and could not be
    put on the condition's controller, or the recording was lost with the control process).
    The experimenter restarts it (``restart=True``), which clears the mark. Returns None when
    nothing was in progress.
    """
    step = next_step(participant)
    if step.kind not in ("practice", "trial") or not step.in_progress:
        return None
    s = session_of(participant, step.condition_key or "")
    s.interrupted_reason = reason
    commit(session, f"could not mark the {step.kind} interrupted")
    return next_step(participant)


def steps_in_progress(session: Session) -> list[tuple[Participant, Step]]:
    """Every participant whose practice or trial was started and not ended (nor interrupted).

    After a restart of the web or control process these are the steps whose controller must
    be put back on the rig before anyone continues.
    """
    from sqlalchemy import and_, or_, select

    rows = session.scalars(
        select(ConditionSession).where(
            ConditionSession.interrupted_reason.is_(None),
            or_(
                and_(
                    ConditionSession.practice_started_at.is_not(None),
                    ConditionSession.practice_ended_at.is_(None),
                ),
                and_(
                    ConditionSession.trial_started_at.is_not(None),
                    ConditionSession.trial_ended_at.is_(None),
                ),
            ),
        )
    ).all()
    found = []
    for s in rows:
        participant = session.get(Participant, s.participant_id)
        if participant is None or participant.withdrawn:
            continue
        step = next_step(participant)
        if step.in_progress and step.kind in ("practice", "trial"):
            found.append((participant, step))
    return found


def link_recording(
    session: Session, participant: Participant, condition: Condition | str, kind: str, path: str
) -> Recording:
    """Link a recorded episode (HDF5) or telemetry file to the participant's session."""
    if kind not in RECORDING_KINDS:
        raise StudyValidationError(
            f"recording kind must be one of {', '.join(RECORDING_KINDS)}, got {kind!r}"
        )
    s = session_of(participant, condition)
    rec = Recording(session_id=s.id, kind=kind, path=str(path), created_at=utcnow())
    s.recordings.append(rec)
    commit(session, "could not link recording")
    return rec


def _not_before(t: datetime, start: datetime | None, what: str) -> datetime:
    if start is not None and t < start:
        raise StudyValidationError(
            f"{what} {t.isoformat()} is before its start {start.isoformat()}"
        )
    return t
