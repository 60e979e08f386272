"""The guided study session: one registry of actions, shared by the console page and the API.

The order of steps is the studies library's (``next_step``); this module adds what the rig
must do at each step. A practice or trial starts only after the control process has
confirmed the condition's controller, ``k_f`` and leader compensation (on or off; set,
then read back from its status);
an offline rig or a refusal stops the step with a message, so a participant never works
under the wrong condition. Each trial is recorded as an episode linked to the session;
the episode names the controller the rig ran (the control process writes it) and, once
the experimenter enters it, the outcome.

Messages returned here are shown on the console, which the participant may see: they
name the blind label only, never the controller or its gain (details go to the log).

When no rig is attached (``start_control`` off: the console drives a rig it does not own,
or none), steps go on with "no rig attached"; the experimenter sets the controller.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from gelloforce.app.web.state import AppState
from gelloforce.app.web.supervisor import RigOffline
from gelloforce.studies.errors import StepOrderError

log = logging.getLogger(__name__)

NO_RIG = "no rig attached"
K_F_TOLERANCE = 1e-9


class ControllerNotConfirmed(StepOrderError):
    """The rig did not confirm the condition's controller, so the step was not started."""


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


def rig_note(state: AppState, participant: Any, what: str, outcome: str, **extra: Any) -> None:
    """Log a rig action for the participant's console (keyed by id: codes repeat across studies)."""
    state.rig_log.append(
        {
            "t": time.time(),
            "participant_id": getattr(participant, "id", None),
            "participant": getattr(participant, "code", "-"),
            "action": what,
            "outcome": outcome,
            **extra,
        }
    )
    del state.rig_log[:-200]


def _rig_attached(state: AppState) -> bool:
    return bool(state.settings.start_control)


def confirm_controller(
    state: AppState, law: str, k_f: float, label: str, compensation: bool = False
) -> tuple[str, float]:
    """Set the rig's controller, gain and leader compensation, read them back; returns
    what the rig runs (controller, k_f).

    Raises:
        ControllerNotConfirmed: the rig is offline, refused, or reports something else. The
            message names only the blind ``label``; the reason with numbers is logged.
    """
    try:
        state.rig.call("set_controller", law)
        state.rig.call("set_kf", k_f)
        state.rig.call("set_compensation", bool(compensation))
        status = state.rig.call("status")
    except RigOffline as exc:
        raise ControllerNotConfirmed(
            f"{label} could not be applied: {exc}; wait until the rig is running and try again"
        ) from None
    except Exception as exc:  # ControlError/ControlTimeout: the step stops
        log.warning("rig refused %s (%s, k_f %s): %s", label, law, k_f, exc)
        raise ControllerNotConfirmed(
            f"the rig refused the settings of {label} ({type(exc).__name__}; details in the "
            "server log); check the study's conditions against the rig's limits"
        ) from None
    running = (status.controller, status.k_f)
    if (
        running[0] != law
        or not abs(running[1] - float(k_f)) <= K_F_TOLERANCE
        or status.compensation != bool(compensation)
    ):
        log.warning(
            "rig runs %s, k_f %s, compensation %s instead of %s, k_f %s, compensation %s",
            *running,
            status.compensation,
            law,
            k_f,
            bool(compensation),
        )
        raise ControllerNotConfirmed(
            f"the rig did not confirm the settings of {label} (it reports other ones; see the "
            "server log)"
        )
    return running


def apply_condition(state: AppState, participant: Any, condition: Any) -> str:
    """Put the rig on ``condition``'s controller, confirmed; returns the outcome in words.

    Raises:
        ControllerNotConfirmed: see :func:`confirm_controller` (also logged for the console).
    """
    if not _rig_attached(state):
        rig_note(state, participant, "controller switch", NO_RIG)
        return NO_RIG
    try:
        confirm_controller(
            state,
            condition.feedback_law,
            condition.k_f,
            condition.blind_label,
            bool(getattr(condition, "compensation", False)),
        )
    except ControllerNotConfirmed as exc:
        rig_note(state, participant, "controller switch", f"not confirmed: {exc}")
        raise
    rig_note(state, participant, "controller switch", "confirmed")
    return "confirmed"


def restore_rig(state: AppState) -> None:
    """After the control process (re)started: put back the active step's controller.

    Runs from the supervisor's ``on_ready`` before anyone else may command the rig, both
    on the web server's start-up (the database may say a step is in progress) and after
    a control-process restart. A trial in progress lost its recording with the old process,
    so it is marked interrupted; a practice goes on if the rig confirms its controller and
    is marked interrupted otherwise. Only one step can own the rig: if several practices
    are in progress, the most recently started keeps it and the others are interrupted.
    """
    from gelloforce.studies import get_participant_by_id, interrupt_step, steps_in_progress

    with state.sessions() as db:
        active = []
        for p, step in steps_in_progress(db):
            s = p.session_for_period(step.period)
            cond = s.condition
            started = s.trial_started_at if step.kind == "trial" else s.practice_started_at
            active.append(
                (
                    started,
                    p.id,
                    p.code,
                    step.kind,
                    cond.feedback_law,
                    cond.k_f,
                    cond.blind_label,
                    bool(cond.compensation),
                )
            )
        db.commit()  # hold no SQLite lock while talking to the rig
    active.sort(reverse=True)

    def interrupt(pid: int, code: str, reason: str) -> None:
        with state.sessions() as db:
            interrupt_step(db, get_participant_by_id(db, pid), reason)
        rig_note(state, _Ref(pid, code), "step interrupted", reason, restart=True)

    for i, (_, pid, code, kind, law, k_f, label, compensation) in enumerate(active):
        if i == 0 and _rig_attached(state):
            try:
                confirm_controller(state, law, k_f, label, compensation)
                rig_note(state, _Ref(pid, code), "controller switch", "confirmed", restart=True)
            except ControllerNotConfirmed as exc:
                rig_note(
                    state,
                    _Ref(pid, code),
                    "controller switch",
                    f"not confirmed: {exc}",
                    restart=True,
                )
                interrupt(pid, code, f"after a restart the rig could not be put back on {label}")
                continue
        elif i > 0:
            interrupt(pid, code, "another participant's step took the rig")
            continue
        if kind == "trial":
            interrupt(
                pid,
                code,
                "the control process restarted during the trial and its recording was lost",
            )
        elif _rig_attached(state):
            _restart_practice_recording(state, pid)


def _restart_practice_recording(state: AppState, pid: int) -> None:
    """A practice that goes on after a restart records anew (the old file died with the process)."""
    from gelloforce.studies import get_participant_by_id, next_step

    with state.sessions() as db:
        p = get_participant_by_id(db, pid)
        step = next_step(p)
        cond = p.study.condition(step.condition_key)
        db.commit()
        _start_recording(state, p, cond, step.period, phase="practice", required=False)


@dataclass(frozen=True)
class _Ref:
    """A participant by id and code, for log entries written without a DB session."""

    id: int
    code: str


def _condition(participant: Any, key: str) -> Any:
    return participant.study.condition(key)


def _current(participant: Any) -> Any:
    from gelloforce.studies import next_step

    return next_step(participant)


def _consent(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import record_consent

    record_consent(db, p)
    return ActionResult("consent recorded")


def _check_rig_free(db: Session, p: Any) -> None:
    """One rig, one step: another participant's practice or trial in progress owns it."""
    from gelloforce.studies import steps_in_progress

    for other, step in steps_in_progress(db):
        if other.id != p.id:
            raise StepOrderError(
                f"{other.code}'s {step.kind} with {step.condition_label} is still in progress "
                "on the rig; end it (or restart it later) before starting another step"
            )


def _check_restart(step: Any, data: ActionInput) -> bool:
    """A step in progress may only be started again as an explicit restart."""
    if step.in_progress and not data.restart:
        raise StepOrderError(f"{step.describe()}: end it, or restart it")
    return step.in_progress


def _start_practice(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import start_practice

    step = _current(p)
    key = _require_key(step, "practice")
    restart = _check_restart(step, data)
    _check_rig_free(db, p)
    cond = _condition(p, key)
    db.commit()  # release the SQLite write lock while the rig is being talked to
    if restart and _rig_attached(state):
        _discard_recording(state, p)
    outcome = apply_condition(state, p, cond)
    # The practice is recorded too (same controller check in its metadata), but a recording
    # that fails does not stop the practice: it is not a measurement.
    recording = _start_recording(state, p, cond, step.period, phase="practice", required=False)
    try:
        start_practice(db, p, key, restart=restart)
    except Exception:  # nothing was being recorded, or the rig is gone
        _discard_recording(state, p)
        raise
    return ActionResult(
        f"practice with {cond.blind_label} started (controller: {outcome}; recording: {recording})"
    )


def _end_practice(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import end_practice

    key = _require_key(_current(p), "practice")
    end_practice(db, p, key)
    saved = _stop_recording(state, db, p, key, "practice")
    return ActionResult(f"practice ended; {saved}")


def _start_trial(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import start_trial

    step = _current(p)
    key = _require_key(step, "trial")
    restart = _check_restart(step, data)
    _check_rig_free(db, p)
    cond = _condition(p, key)
    db.commit()  # release the SQLite write lock while the rig is being talked to
    if restart and _rig_attached(state):
        _discard_recording(state, p)
    outcome = apply_condition(state, p, cond)
    _require_engaged(state, p, cond)
    recording = _start_recording(state, p, cond, step.period)
    try:
        start_trial(db, p, key, restart=restart)
    except Exception:
        _discard_recording(state, p)
        raise
    return ActionResult(
        f"trial with {cond.blind_label} started (controller: {outcome}; recording: {recording})"
    )


class RigNotEngaged(StepOrderError):
    """A measured trial was asked for while the follower does not follow GELLO."""


def _require_engaged(state: AppState, p: Any, cond: Any) -> None:
    """A measured trial needs the follower engaged: a trial recorded with the arm
    standing still measures nothing (nothing is recorded or started when it is not)."""
    if not _rig_attached(state):
        return
    try:
        engaged = bool(state.rig.call("status").engaged)
    except Exception as exc:  # RigOffline, a timeout: the trial cannot be measured either
        raise RigNotEngaged(
            f"the trial with {cond.blind_label} was not started: the rig did not answer ({exc})"
        ) from None
    if not engaged:
        rig_note(state, p, "start trial", "refused: the rig is not engaged")
        raise RigNotEngaged(
            f"the trial with {cond.blind_label} was not started: the rig is not engaged. Put "
            "GELLO in the follower's pose, press Engage, then start the trial"
        )


def _engage(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    """Engage the rig from the session page (the same command as the operator page's)."""
    if not _rig_attached(state):
        rig_note(state, p, "engage", NO_RIG)
        return ActionResult(f"engage: {NO_RIG}")
    try:
        state.rig.call("engage")
    except Exception as exc:  # EngageRefused names the joints that are not aligned
        rig_note(state, p, "engage", f"refused: {exc}")
        raise RigNotEngaged(f"the rig did not engage: {exc}") from None
    rig_note(state, p, "engage", "engaged")
    return ActionResult("rig engaged")


def _end_trial(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import end_trial

    key = _require_key(_current(p), "trial")
    end_trial(db, p, key)  # commits: the trial's end is stored before the rig is asked
    return ActionResult(f"trial ended; {_stop_recording(state, db, p, key, 'episode')}")


def _stop_recording(state: AppState, db: Session, p: Any, key: str, kind: str) -> str:
    """Finish the step's episode and link it to the session as ``kind``; says what happened."""
    from gelloforce.studies import link_recording

    if not _rig_attached(state):
        saved = f"{NO_RIG}, no episode"
    else:
        try:
            episode = state.rig.call("stop_episode", None)
            link_recording(db, p, key, kind, episode["path"])
            saved = f"episode saved ({episode.get('steps', '?')} steps)"
        except RigOffline:
            saved = "rig offline, no episode"
        except Exception as exc:  # e.g. the control process restarted mid-step
            saved = f"no episode: {exc}"
    rig_note(state, p, "stop recording", saved)
    return saved


def _outcome(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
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


def _label_episodes(s: Any, data: ActionInput) -> str:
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


def _tlx_link(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import issue_tlx_token

    key = _require_key(_current(p), "tlx")
    token = issue_tlx_token(db, p, key, ttl_s=state.settings.tlx_token_ttl_s)
    return ActionResult("participant link created", tlx_token=token)


def _feedback(state: AppState, db: Session, p: Any, data: ActionInput) -> ActionResult:
    from gelloforce.studies import submit_feedback

    _require_key(_current(p), "feedback", needs_condition=False)
    submit_feedback(db, p, data.feedback)
    return ActionResult("feedback recorded" if data.feedback.strip() else "feedback declined")


def _require_key(step: Any, kind: str, needs_condition: bool = True) -> str:
    if step.kind != kind:
        raise StepOrderError(f"the next step is {step.describe()}, not {kind}")
    return step.condition_key if needs_condition else ""


def _discard_recording(state: AppState, p: Any) -> None:
    """Drop an episode still being recorded (a restarted trial records anew)."""
    try:
        state.rig.call("discard_episode")
        rig_note(state, p, "discard recording", "discarded")
    except Exception:
        pass


def _start_recording(
    state: AppState,
    p: Any,
    cond: Any,
    period: int | None,
    phase: str = "trial",
    required: bool = True,
) -> str:
    """Start the step's episode; the control process writes the controller it runs.

    Raises:
        ControllerNotConfirmed: ``required`` and the rig could not start recording (the
            trial is not started).
    """
    if not _rig_attached(state):
        rig_note(state, p, "start recording", NO_RIG)
        return NO_RIG
    out_dir = state.settings.episodes_dir / "studies" / str(p.study_id) / p.code
    if phase != "trial":
        out_dir = out_dir / phase
    metadata = {
        "study_id": p.study_id,
        "participant": p.code,
        "condition": cond.key,
        "condition_label": cond.blind_label,
        "period": period,
        "phase": phase,
        "record_images": state.settings.study_images,  # read (and dropped) by the recorder
    }
    try:
        state.rig.call("start_episode", str(out_dir), metadata)
    except Exception as exc:  # RigOffline, ControlError: the trial stops here
        rig_note(state, p, "start recording", f"not started: {exc}")
        if not required:
            return "not started"
        raise ControllerNotConfirmed(
            f"the {phase} with {cond.blind_label} was not started: recording failed ({exc})"
        ) from None
    rig_note(state, p, "start recording", "started")
    return "started"


Action = Callable[[AppState, Session, Any, ActionInput], ActionResult]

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
    state: AppState, db: Session, participant: Any, action: str, data: ActionInput
) -> ActionResult:
    """Run one guided-session action; unknown names and out-of-order steps raise clear errors."""
    from gelloforce.studies.errors import NotFoundError

    handler = ACTIONS.get(action)
    if handler is None:
        raise NotFoundError(f"unknown session action {action!r}; known: {', '.join(ACTIONS)}")
    return handler(state, db, participant, data)
