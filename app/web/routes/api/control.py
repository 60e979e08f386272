"""Operator commands to the rig, its health, and the recorded episodes (with 3D replay)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from fastapi import APIRouter, HTTPException, Query

from gelloforce.app.web.deps import CurrentUser, State
from gelloforce.app.web.schemas.control import (
    ControllerSet,
    ControlReply,
    EpisodeStart,
    EpisodeStop,
    GainSet,
    Health,
    TaskReset,
)
from gelloforce.control import messages as msg
from gelloforce.episode.layout import EPISODE_SUFFIXES

if TYPE_CHECKING:
    from gelloforce.app.web.state import AppState

#: Folder (inside data_dir) of the demonstrations recorded from the operator view.
OPERATOR_DATASET = "episodes/operator"

router = APIRouter(prefix="/api/control", tags=["control"])

#: Longest episode name accepted (a relative path under ``episodes/``); NAME_MAX per part.
EPISODE_NAME_MAX = 1024
EPISODE_PART_MAX = 255


def health_of(state: AppState) -> Health:
    return Health(
        **state.rig.health(),
        telemetry_clients=state.hub.client_count,
        telemetry_received=state.hub.received,
    )


def _reply(value: msg.Reply) -> ControlReply:
    """The control process's typed reply as the API's ``{"reply": {...}}``."""
    return ControlReply(reply=value.to_wire())


@router.get("/health", response_model=Health)
def health(user: CurrentUser, state: State) -> Health:
    """Process state, restarts, and the loop's rate, overruns, bus errors and engagement."""
    return health_of(state)


@router.post("/engage", response_model=ControlReply)
def engage(user: CurrentUser, state: State) -> ControlReply:
    """Refused (409) unless leader and follower are within the engage tolerance."""
    return _reply(state.rig.call(msg.Engage()))


@router.post("/disengage", response_model=ControlReply)
def disengage(user: CurrentUser, state: State) -> ControlReply:
    return _reply(state.rig.call(msg.Disengage()))


@router.post("/estop", response_model=ControlReply)
def estop(user: CurrentUser, state: State) -> ControlReply:
    return _reply(state.rig.call(msg.Estop()))


@router.post("/clear-estop", response_model=ControlReply)
def clear_estop(user: CurrentUser, state: State) -> ControlReply:
    return _reply(state.rig.call(msg.ClearEstop()))


@router.post("/recover", response_model=ControlReply)
def recover(user: CurrentUser, state: State) -> ControlReply:
    """After a robot fault (a reflex, a lost connection), once the operator has checked
    that the robot is safe: the robot's own error recovery, then the loop's fault cleared.
    Refused (409) for a follower that cannot fault (the simulated Panda)."""
    return _reply(state.rig.call(msg.Recover()))  # Recover.timeout_s: libfranka's recovery


def refuse_during_study_step(state: AppState, what: str) -> None:
    """409 while a study practice or trial runs: its controller and recording are the study's.

    Engage, disengage and e-stop stay free (safety); changing the controller, the gain or
    the recording from the operator view would put the participant under another
    condition than the allocated one, or cut the trial's episode.
    """
    from gelloforce.studies import steps_in_progress
    from gelloforce.studies.errors import StepOrderError

    with state.sessions() as db:
        active = [(p.code, step.kind, step.condition_label) for p, step in steps_in_progress(db)]
        db.commit()
    if active:
        code, kind, label = active[0]
        raise StepOrderError(
            f"cannot {what}: a study step is in progress ({code}'s {kind} with {label}); "
            "the controller and the recording are the study's until the step ends"
        )


@router.post("/controller", response_model=ControlReply)
def set_controller(body: ControllerSet, user: CurrentUser, state: State) -> ControlReply:
    """Refused (409) while a study step is in progress."""
    refuse_during_study_step(state, "change the controller")
    return _reply(state.rig.call(msg.SetController(name=body.controller)))


@router.post("/kf", response_model=ControlReply)
def set_kf(body: GainSet, user: CurrentUser, state: State) -> ControlReply:
    """k_f beyond the control process's k_f_max is refused with 409 and its reason, and so
    is any k_f while a study step is in progress."""
    refuse_during_study_step(state, "change k_f")
    return _reply(state.rig.call(msg.SetKf(k_f=body.k_f)))


@router.post("/reset", response_model=ControlReply)
def reset_task(body: TaskReset, user: CurrentUser, state: State) -> ControlReply:
    return _reply(state.rig.call(msg.ResetTask(seed=body.seed)))


def _recording(state: AppState) -> bool:
    """Whether an episode is being recorded now: asked of the control process itself
    (the health's status is up to a poll old, and a replay right after a stop was
    refused on it); without a control process, nothing records."""
    try:
        return state.rig.call(msg.Status()).recording
    except Exception:
        return False


@router.post("/episode/start", response_model=ControlReply)
def start_episode(body: EpisodeStart, user: CurrentUser, state: State) -> ControlReply:
    """Refused (409) during a study step and while the 3D view replays an episode (the
    operator would record while watching a recording instead of the rig)."""
    refuse_during_study_step(state, "record from the operator view")
    playing = state.viewer.replaying if state.viewer is not None else None
    if playing is not None:
        raise HTTPException(
            409, f"cannot record: the 3D view is replaying {playing}; stop the replay first"
        )
    out_dir = state.settings.data_dir / OPERATOR_DATASET
    metadata = {"operator": user.username, "note": body.note, "started_unix_s": time.time()}
    return _reply(state.rig.call(msg.StartEpisode(out_dir=str(out_dir), metadata=metadata)))


@router.post("/episode/stop", response_model=ControlReply)
def stop_episode(body: EpisodeStop, user: CurrentUser, state: State) -> ControlReply:
    refuse_during_study_step(state, "stop the recording")
    return _reply(state.rig.call(msg.StopEpisode(success=body.success)))  # StopEpisode.timeout_s


@router.post("/episode/discard", response_model=ControlReply)
def discard_episode(user: CurrentUser, state: State) -> ControlReply:
    refuse_during_study_step(state, "discard the recording")
    return _reply(state.rig.call(msg.DiscardEpisode()))


def list_episode_files(episodes_dir: Path) -> list[dict[str, object]]:
    if not episodes_dir.exists():
        return []
    # Links are not followed: a link in the data folder must not reveal what it points at
    # (size, time), and replay refuses anything outside the folder anyway.
    root = episodes_dir.resolve()
    files = [
        p
        for p in episodes_dir.rglob("*")
        if p.suffix in EPISODE_SUFFIXES
        and not p.is_symlink()
        and p.is_file()
        and root in p.resolve().parents
    ]
    files.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    return [
        {
            "name": str(p.relative_to(episodes_dir)),
            "bytes": p.stat().st_size,
            "mtime": p.stat().st_mtime,
        }
        for p in files
    ]


@router.get("/episodes")
def episodes(user: CurrentUser, state: State) -> list[dict[str, object]]:
    """Recorded episode files under ``data_dir/episodes``, newest first."""
    return list_episode_files(state.settings.episodes_dir)


def resolve_episode(episodes_dir: Path, name: str) -> Path:
    """The file ``name`` inside ``episodes_dir``; anything outside it is refused."""
    if "\x00" in name or any(len(part) > EPISODE_PART_MAX for part in name.split("/")):
        # A NUL byte or a part longer than NAME_MAX is no file name: the OS would raise.
        raise HTTPException(422, "episode name: no NUL bytes, at most 255 characters per part")
    root = episodes_dir.resolve()
    try:
        path = (root / name).resolve()
        found = root in path.parents and path.suffix in EPISODE_SUFFIXES and path.is_file()
    except (OSError, ValueError):
        found = False
    if not found:
        raise HTTPException(404, f"no episode {name[:200]!r}")
    return path


@router.post("/episodes/replay", response_model=ControlReply)
def replay_episode(
    name: Annotated[str, Query(min_length=1, max_length=EPISODE_NAME_MAX)],
    user: CurrentUser,
    state: State,
    speed: Annotated[float, Query(ge=0.01, le=10.0)] = 1.0,
) -> ControlReply:
    """Play a recorded episode back in the 3D view (the live view resumes when it ends),
    at ``speed`` recorded seconds per second (0.25: a slow motion of a contact).

    Refused (409) while another replay plays, while an episode is being recorded (the
    view must show the rig then) and without a 3D view."""
    from gelloforce.app.web.viewer.replay import ReplayBusyError

    path = resolve_episode(state.settings.episodes_dir, name)
    if state.viewer is None:
        raise HTTPException(409, "the 3D viewer is not running (viser_port is 0)")
    if _recording(state):
        raise HTTPException(409, "cannot replay while an episode is being recorded")
    try:
        steps = state.viewer.replay(path, name, speed)
    except ReplayBusyError as exc:
        raise HTTPException(409, str(exc)) from None
    except (OSError, ValueError, KeyError) as exc:  # a corrupted or empty file
        raise HTTPException(422, f"cannot replay {name[:200]!r}: {exc}") from None
    return ControlReply(reply={**state.viewer.replay_status(), "steps": steps})


@router.get("/episodes/replay", response_model=ControlReply)
def replay_status(user: CurrentUser, state: State) -> ControlReply:
    """The replay playing in the 3D view (name, step, time, duration), or playing: false."""
    if state.viewer is None:
        return ControlReply(reply={"playing": False})
    return ControlReply(reply=state.viewer.replay_status())


@router.post("/episodes/replay/stop", response_model=ControlReply)
def stop_replay(user: CurrentUser, state: State) -> ControlReply:
    """End the replay; the 3D view shows the rig again."""
    stopped = state.viewer.stop_replay() if state.viewer is not None else False
    return ControlReply(reply={"stopped": stopped})
