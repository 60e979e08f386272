"""Runs one episode on the simulated rig with an operator in the loop.

An *operator* is whatever moves the virtual GELLO's hand: a scripted expert (to record
demonstrations) or a trained policy (to evaluate it). Both go through exactly the same
path — hand → GELLO joints → Dynamixel bus → FP loop → follower → ``tau_ext`` → leader —
which is the point: demonstrations, rollouts and teleoperation share one control stack.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar

import numpy as np

from gelloforce.control.loop import LoopSample, TeleopLoop
from gelloforce.control.recorder import EpisodeRecorder

if TYPE_CHECKING:
    import mujoco

    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig


@dataclass(frozen=True)
class OperatorAction:
    """What an operator wants this tick: a hand target for GELLO's joints and trigger."""

    q_hand_rad: np.ndarray  # (7,)
    gripper: float  # 0 released .. 1 squeezed
    done: bool = False
    phase: str = ""


class HandAction(Protocol):
    """What :func:`run_episode` reads of an operator's action (:class:`OperatorAction`,
    an expert's ``ExpertAction``)."""

    @property
    def q_hand_rad(self) -> np.ndarray: ...
    @property
    def gripper(self) -> float: ...
    @property
    def done(self) -> bool: ...
    @property
    def phase(self) -> str: ...


_Action_co = TypeVar("_Action_co", bound=HandAction, covariant=True)
_Action = TypeVar("_Action", bound=HandAction)


class Operator(Protocol[_Action_co]):
    """Something that acts on the simulated operator hand once per control tick."""

    @property
    def max_duration_s(self) -> float: ...

    def reset(self, rig: SimRig, seed: int) -> None: ...
    def act(self, sample: LoopSample, rig: SimRig) -> _Action_co: ...


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    steps: int
    sim_duration_s: float
    wall_duration_s: float
    path: str | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    phases: dict[str, int] = field(default_factory=dict)
    fault: str | None = None
    timed_out: bool = False
    """The operator never said it was done within ``max_duration_s`` (and no fault)."""
    failure: str | None = None
    """Why a failed episode failed, in words: the fault, or the task's
    ``describe_failure`` where it has one (the drawer, the whiteboard); None on success."""


def settle(loop: TeleopLoop, ticks: int) -> LoopSample:
    """Tick disengaged (bias/deadband calibration happens in the first such ticks)."""
    sample = loop.tick()
    for _ in range(ticks - 1):
        sample = loop.tick()
    return sample


def run_episode(
    rig: SimRig,
    loop: TeleopLoop,
    operator: Operator[_Action],
    seed: int,
    recorder: EpisodeRecorder | None = None,
    out_dir: str | Path | None = None,
    metadata: Mapping[str, object] | None = None,
    engage_ticks: int | None = None,
    linger_s: float = 0.5,
    on_tick: Callable[[LoopSample, _Action], None] | None = None,
    episode_index: int | str | None = None,
) -> EpisodeResult:
    """Reset the task to ``seed``, engage, let the operator act until done or time-out.

    The loop holds for ``engage_ticks`` first (default: its bias calibration's length,
    so every episode, demonstration or rollout, starts from a scene settled as long).
    The episode is recorded from the moment the loop is engaged. After the operator says
    it is done, the loop runs ``linger_s`` more so the success check sees a settled scene
    (0 stops at once). ``on_tick(sample, action)`` sees every engaged tick, for tests and
    diagnostics. ``episode_index`` names the recorded file (default: the next free
    index). The success check is told whether the operator's last trigger command
    was open, so a nut still held on the peg does not count as placed.
    """
    wall0 = time.perf_counter()
    loop.disengage()
    rig.reset(seed)
    operator.reset(rig, seed)
    # A new episode is a new start: a fault latched by the previous one (e.g. a policy
    # that drove the arm into the door) was recorded in that episode's result; the scene
    # has been reset, so acknowledge it the way the operator would before engaging.
    loop.clear_estop()
    sample = settle(
        loop, loop.config.bias_calibration_ticks if engage_ticks is None else engage_ticks
    )
    loop.engage()
    if recorder is not None:
        if out_dir is None:
            raise ValueError("recording an episode needs out_dir")
        recorder.start(out_dir, {**(metadata or {}), "seed": seed}, episode_index)
    rate = loop.config.rate_hz
    max_ticks = int(operator.max_duration_s * rate)
    phases: Counter[str] = Counter()
    linger_left: int | None = None
    fault = None
    action = None
    for _ in range(max_ticks):
        sample = loop.tick()
        if sample.fault:
            fault = sample.fault
            break
        action = operator.act(sample, rig)
        phases[action.phase] += 1
        rig.set_hand_target(action.q_hand_rad, float(np.clip(action.gripper, 0.0, 1.0)))
        if on_tick is not None:
            on_tick(sample, action)
        if action.done and linger_left is None:
            linger_left = int(linger_s * rate)
        if linger_left is not None:
            linger_left -= 1
            if linger_left <= 0:
                break
    model, data = rig.follower.model, rig.follower.data
    gripper_open = None if action is None else bool(action.gripper < 0.5)
    success = bool(rig.task.success(model, data, gripper_open=gripper_open)) and fault is None
    metrics = {k: float(v) for k, v in rig.task.metrics(model, data).items()}
    failure = None if success else describe_failure(rig.task, model, data, fault)
    path = None
    steps = 0
    if recorder is not None:
        extra: dict[str, object] = {"metrics": metrics, "phases": dict(phases), "fault": fault}
        if failure is not None:
            extra["failure"] = failure
        expert_log = _expert_log_metadata(operator)
        if expert_log is not None:
            extra["expert"] = expert_log
        result = recorder.stop(success, extra)
        path, steps = result["path"], result["steps"]
    loop.disengage()
    return EpisodeResult(
        seed=seed,
        success=success,
        steps=steps or sum(phases.values()),
        sim_duration_s=sum(phases.values()) / rate,
        wall_duration_s=time.perf_counter() - wall0,
        path=path,
        metrics=metrics,
        phases=dict(phases),
        fault=fault,
        timed_out=fault is None and linger_left is None,
        failure=failure,
    )


def describe_failure(
    task: object, model: mujoco.MjModel, data: mujoco.MjData, fault: str | None
) -> str | None:
    """The words for a failed episode: the loop's fault, else what the task says (None
    for a task without ``describe_failure``). Rollouts of either mode call it."""
    if fault is not None:
        return f"fault: {fault}"
    describe = getattr(task, "describe_failure", None)
    return None if describe is None else str(describe(model, data))


def _expert_log_metadata(operator: object) -> dict[str, bool | int] | None:
    """What a scripted expert's log says about the episode, for its metadata: whether the
    first grasp was a planted miss, how many recoveries followed, whether it gave up. A
    dataset can then be split by recoveries, which the recorded signals alone only show
    to someone who knows what to look for. None for operators without a log (a policy)."""
    log = getattr(operator, "log", None)
    if log is None or not hasattr(log, "recoveries"):
        return None
    return {
        "planted_miss": bool(getattr(log, "planted_miss", False)),
        "recoveries": int(log.recoveries),
        "gave_up": bool(getattr(log, "gave_up", False)),
    }
