"""What the rig does for a study: the condition's controller confirmed, the rig engaged
for a measured trial, each step's episode started, finished or dropped.

The study's order of steps is ``studies``' (``next_step``), and the actions the console
and the API offer are ``app/web/guided.py``'s; this module is the rig side of them. Every
command goes to the control process as a typed message (``control/messages.py``), so
the type checker sees what is sent and what comes back.

A practice or trial starts only after the control process has confirmed the condition's
controller, ``k_f`` and leader compensation (set, then read back from its status); an
offline rig or a refusal stops the step with a message, so a participant never works
under the wrong condition. Messages name the blind label only, never the controller or
its gain (the participant may see the console; details go to the log).

When no rig is attached (``start_control`` off: the console drives a rig it does not own,
or none), steps go on with "no rig attached"; the experimenter sets the controller.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from sqlalchemy.orm import Session

from gelloforce.app.web.state import AppState
from gelloforce.app.web.supervisor import RigOffline
from gelloforce.control import messages as msg
from gelloforce.studies.errors import StepOrderError

if TYPE_CHECKING:
    from gelloforce.studies.models import Condition, Participant

log = logging.getLogger(__name__)

NO_RIG = "no rig attached"
K_F_TOLERANCE = 1e-9


class ParticipantLike(Protocol):
    """What a rig note needs of a participant: the ORM row or a :class:`ParticipantRef`."""

    @property
    def id(self) -> int: ...

    @property
    def code(self) -> str: ...


@dataclass(frozen=True)
class ParticipantRef:
    """A participant by id and code, for log entries written without a DB session."""

    id: int
    code: str


class ControllerNotConfirmed(StepOrderError):
    """The rig did not confirm the condition's controller, so the step was not started."""


class RigNotEngaged(StepOrderError):
    """A measured trial was asked for while the follower does not follow GELLO."""


def require_engaged(state: AppState, p: Participant, cond: Condition) -> None:
    """A measured trial needs the follower engaged: a trial recorded with the arm
    standing still measures nothing (nothing is recorded or started when it is not)."""
    if not rig_attached(state):
        return
    try:
        engaged = state.rig.call(msg.Status()).engaged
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


def engage_rig(state: AppState, p: Participant) -> str:
    """Engage the rig for ``p``'s step; what happened, in words.

    Raises:
        RigNotEngaged: the control process refused (it names the joints not aligned).
    """
    if not rig_attached(state):
        rig_note(state, p, "engage", NO_RIG)
        return f"engage: {NO_RIG}"
    try:
        state.rig.call(msg.Engage())
    except Exception as exc:  # EngageRefused names the joints that are not aligned
        rig_note(state, p, "engage", f"refused: {exc}")
        raise RigNotEngaged(f"the rig did not engage: {exc}") from None
    rig_note(state, p, "engage", "engaged")
    return "rig engaged"


def rig_note(
    state: AppState, participant: ParticipantLike, what: str, outcome: str, **extra: object
) -> None:
    """Log a rig action for the participant's console (keyed by id: codes repeat across studies)."""
    state.rig_log.append(
        {
            "t": time.time(),
            "participant_id": participant.id,
            "participant": participant.code,
            "action": what,
            "outcome": outcome,
            **extra,
        }
    )
    del state.rig_log[:-200]


def rig_attached(state: AppState) -> bool:
    """Whether this web app owns a control process (``start_control``)."""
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
        state.rig.call(msg.SetController(name=law))
        state.rig.call(msg.SetKf(k_f=float(k_f)))
        state.rig.call(msg.SetCompensation(on=bool(compensation)))
        status = state.rig.call(msg.Status())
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


def apply_condition(state: AppState, participant: Participant, condition: Condition) -> str:
    """Put the rig on ``condition``'s controller, confirmed; returns the outcome in words.

    Raises:
        ControllerNotConfirmed: see :func:`confirm_controller` (also logged for the console).
    """
    if not rig_attached(state):
        rig_note(state, participant, "controller switch", NO_RIG)
        return NO_RIG
    try:
        confirm_controller(
            state,
            condition.feedback_law,
            condition.k_f,
            condition.blind_label,
            bool(condition.compensation),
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
            s = p.session_for_period(step.condition_period()[1])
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
        rig_note(state, ParticipantRef(pid, code), "step interrupted", reason, restart=True)

    for i, (_, pid, code, kind, law, k_f, label, compensation) in enumerate(active):
        if i == 0 and rig_attached(state):
            try:
                confirm_controller(state, law, k_f, label, compensation)
                rig_note(
                    state, ParticipantRef(pid, code), "controller switch", "confirmed", restart=True
                )
            except ControllerNotConfirmed as exc:
                rig_note(
                    state,
                    ParticipantRef(pid, code),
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
        elif rig_attached(state):
            restart_practice_recording(state, pid)


def restart_practice_recording(state: AppState, pid: int) -> None:
    """A practice that goes on after a restart records anew (the old file died with the process)."""
    from gelloforce.studies import get_participant_by_id, next_step

    with state.sessions() as db:
        p = get_participant_by_id(db, pid)
        step = next_step(p)
        cond = p.study.condition(step.condition_period()[0])
        db.commit()
        start_recording(state, p, cond, step.period, phase="practice", required=False)


def stop_recording(state: AppState, db: Session, p: Participant, key: str, kind: str) -> str:
    """Finish the step's episode and link it to the session as ``kind``; says what happened."""
    from gelloforce.studies import link_recording

    if not rig_attached(state):
        saved = f"{NO_RIG}, no episode"
    else:
        try:
            episode = state.rig.call(msg.StopEpisode(success=None))
            link_recording(db, p, key, kind, episode.path)
            saved = f"episode saved ({episode.steps} steps)"
        except RigOffline:
            saved = "rig offline, no episode"
        except Exception as exc:  # e.g. the control process restarted mid-step
            saved = f"no episode: {exc}"
    rig_note(state, p, "stop recording", saved)
    return saved


def discard_recording(state: AppState, p: ParticipantLike) -> None:
    """Drop an episode still being recorded (a restarted trial records anew)."""
    try:
        state.rig.call(msg.DiscardEpisode())
        rig_note(state, p, "discard recording", "discarded")
    except Exception:
        pass


def start_recording(
    state: AppState,
    p: Participant,
    cond: Condition,
    period: int | None,
    phase: str = "trial",
    required: bool = True,
) -> str:
    """Start the step's episode; the control process writes the controller it runs.

    Raises:
        ControllerNotConfirmed: ``required`` and the rig could not start recording (the
            trial is not started).
    """
    if not rig_attached(state):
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
        state.rig.call(msg.StartEpisode(out_dir=str(out_dir), metadata=metadata))
    except Exception as exc:  # RigOffline, ControlError: the trial stops here
        rig_note(state, p, "start recording", f"not started: {exc}")
        if not required:
            return "not started"
        raise ControllerNotConfirmed(
            f"the {phase} with {cond.blind_label} was not started: recording failed ({exc})"
        ) from None
    rig_note(state, p, "start recording", "started")
    return "started"
