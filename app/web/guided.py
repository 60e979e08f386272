"""The guided study session: one registry of actions, shared by the console page and the API.

The order of steps is the studies library's (``next_step``); each action here records the
step in the database and asks ``app/web/study_rig.py`` for what the rig must do with it
(the condition's controller confirmed, the rig engaged, the step's episode started,
finished or dropped). Each trial is recorded as an episode linked to the session; the
episode names the controller the rig ran (the control process writes it) and, once the
experimenter enters it, the outcome.

Messages returned here are shown on the console, which the participant may see: they
name the blind label only, never the controller or its gain (details go to the log).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from gelloforce.app.web.state import AppState
from gelloforce.app.web.study_rig import (
    apply_condition,
    discard_recording,
    engage_rig,
    require_engaged,
    rig_attached,
    start_recording,
    stop_recording,
)
from gelloforce.studies.errors import StepOrderError

if TYPE_CHECKING:
    from gelloforce.studies.models import Condition, ConditionSession, Participant
    from gelloforce.studies.schemas import Step

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ActionResult:
    """What an action did, in words for the experimenter, plus an optional TLX link token."""

    message: str
    tlx_token: str | None = None


@dataclass(frozen=True)
class ActionInput:
    """Fields an action may use (form or JSON); each action takes what it needs."""

    success: bool | None = None
    notes: str = ""
    task_time_s: float | None = None
    feedback: str = ""
    restart: bool = False


def _condition(participant: Participant, key: str) -> Condition:
    return participant.study.condition(key)


def _current(participant: Participant) -> Step:
    from gelloforce.studies import next_step

    return next_step(participant)


def _consent(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import record_consent

    record_consent(db, p)
    return ActionResult("consent recorded")


def _check_rig_free(db: Session, p: Participant) -> None:
    """One rig, one step: another participant's practice or trial in progress owns it."""
    from gelloforce.studies import steps_in_progress

    for other, step in steps_in_progress(db):
        if other.id != p.id:
            raise StepOrderError(
                f"{other.code}'s {step.kind} with {step.condition_label} is still in progress "
                "on the rig; end it (or restart it later) before starting another step"
            )


def _check_restart(step: Step, data: ActionInput) -> bool:
    """A step in progress may only be started again as an explicit restart."""
    if step.in_progress and not data.restart:
        raise StepOrderError(f"{step.describe()}: end it, or restart it")
    return step.in_progress


def _start_practice(
    state: AppState, db: Session, p: Participant, data: ActionInput
) -> ActionResult:
    from gelloforce.studies import start_practice

    step = _current(p)
    key = _require_key(step, "practice")
    restart = _check_restart(step, data)
    _check_rig_free(db, p)
    cond = _condition(p, key)
    db.commit()  # release the SQLite write lock while the rig is being talked to
    if restart and rig_attached(state):
        discard_recording(state, p)
    outcome = apply_condition(state, p, cond)
    # The practice is recorded too (same controller check in its metadata), but a recording
    # that fails does not stop the practice: it is not a measurement.
    recording = start_recording(state, p, cond, step.period, phase="practice", required=False)
    try:
        start_practice(db, p, key, restart=restart)
    except Exception:  # nothing was being recorded, or the rig is gone
        discard_recording(state, p)
        raise
    return ActionResult(
        f"practice with {cond.blind_label} started (controller: {outcome}; recording: {recording})"
    )


def _end_practice(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import end_practice

    key = _require_key(_current(p), "practice")
    end_practice(db, p, key)
    saved = stop_recording(state, db, p, key, "practice")
    return ActionResult(f"practice ended; {saved}")


def _start_trial(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import start_trial

    step = _current(p)
    key = _require_key(step, "trial")
    restart = _check_restart(step, data)
    _check_rig_free(db, p)
    cond = _condition(p, key)
    db.commit()  # release the SQLite write lock while the rig is being talked to
    if restart and rig_attached(state):
        discard_recording(state, p)
    outcome = apply_condition(state, p, cond)
    require_engaged(state, p, cond)
    recording = start_recording(state, p, cond, step.period)
    try:
        start_trial(db, p, key, restart=restart)
    except Exception:
        discard_recording(state, p)
        raise
    return ActionResult(
        f"trial with {cond.blind_label} started (controller: {outcome}; recording: {recording})"
    )


def _engage(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    """Engage the rig from the session page (the same command as the operator page's)."""
    return ActionResult(engage_rig(state, p))


def _end_trial(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import end_trial

    key = _require_key(_current(p), "trial")
    end_trial(db, p, key)  # commits: the trial's end is stored before the rig is asked
    return ActionResult(f"trial ended; {stop_recording(state, db, p, key, 'episode')}")


def _outcome(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import record_outcome
    from gelloforce.studies.errors import StudyValidationError

    key = _require_key(_current(p), "outcome")
    if data.success is None:
        raise StudyValidationError("say whether the trial succeeded (success: true or false)")
    s = record_outcome(
        db, p, key, success=data.success, task_time_s=data.task_time_s, notes=data.notes
    )
    labelled = _label_episodes(s, data)
    return ActionResult("outcome recorded" + (f"; {labelled}" if labelled else ""))


def _label_episodes(s: ConditionSession, data: ActionInput) -> str:
    """Write the experimenter's verdict into the trial's episode file(s)."""
    from pathlib import Path

    from gelloforce.episode.outcome import set_outcome

    done = 0
    for rec in s.recordings:
        if rec.kind != "episode" or not Path(rec.path).exists():
            continue
        try:
            set_outcome(
                rec.path,
                bool(data.success),
                {"outcome_notes": data.notes, "task_time_s": s.task_time_s},
            )
            done += 1
        except Exception:  # the outcome is stored in the database either way
            log.exception("could not label episode %s", rec.path)
    return "episode labelled" if done else ""


def _tlx_link(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import issue_tlx_token

    key = _require_key(_current(p), "tlx")
    token = issue_tlx_token(db, p, key, ttl_s=state.settings.tlx_token_ttl_s)
    return ActionResult("participant link created", tlx_token=token)


def _feedback(state: AppState, db: Session, p: Participant, data: ActionInput) -> ActionResult:
    from gelloforce.studies import submit_feedback

    _require_key(_current(p), "feedback", needs_condition=False)
    submit_feedback(db, p, data.feedback)
    return ActionResult("feedback recorded" if data.feedback.strip() else "feedback declined")


def _require_key(step: Step, kind: str, needs_condition: bool = True) -> str:
    """The step's condition key, once ``step`` is of ``kind`` (StepOrderError otherwise)."""
    if step.kind != kind:
        raise StepOrderError(f"the next step is {step.describe()}, not {kind}")
    if not needs_condition:
        return ""
    if step.condition_key is None:  # next_step gives every practice, trial, TLX one
        raise StepOrderError(f"{step.describe()} has no condition")
    return step.condition_key


Action = Callable[[AppState, Session, "Participant", ActionInput], ActionResult]

#: The console's buttons, by the name used in URLs (``/participants/{id}/actions/{name}``).
ACTIONS: dict[str, Action] = {
    "consent": _consent,
    "start_practice": _start_practice,
    "end_practice": _end_practice,
    "engage": _engage,
    "start_trial": _start_trial,
    "end_trial": _end_trial,
    "outcome": _outcome,
    "tlx_link": _tlx_link,
    "feedback": _feedback,
}


def perform(
    state: AppState, db: Session, participant: Participant, action: str, data: ActionInput
) -> ActionResult:
    """Run one guided-session action; unknown names and out-of-order steps raise clear errors."""
    from gelloforce.studies.errors import NotFoundError

    handler = ACTIONS.get(action)
    if handler is None:
        raise NotFoundError(f"unknown session action {action!r}; known: {', '.join(ACTIONS)}")
    return handler(state, db, participant, data)
