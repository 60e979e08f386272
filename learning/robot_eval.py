"""Policy rollouts on a real robot: the policy leads, the experimenter judges.

The real tasks of the paper (drawer opening, whiteboard erasing) are scored by a person
("the drawer moved at least 15 cm"), so each rollout here ends with a label the
experimenter gives, as in ``gelloforce record --operator human``. The robot is driven by
the same :class:`control.loop.TeleopLoop` as in teleoperation, with the policy in the
leader's place (:class:`learning.policy_leader.PolicyLeader`): the alignment check, the
ramp-in, the joint limits and the collision guard all stay on.

The functions take the loop and two callables for the person (``wait_for_start`` and
``judge``), so they run unchanged on the simulated follower in the tests.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.control.loop import TeleopLoop
from gelloforce.learning.policy_leader import PolicyLeader

if TYPE_CHECKING:
    from gelloforce.control.recorder import EpisodeRecorder


@dataclass
class RobotRollout:
    """One rollout: the experimenter's label and how the rollout ended."""

    index: int
    success: bool
    duration_s: float
    ended_by: str
    """``time limit``, ``operator`` (stopped early), or ``fault: <reason>``."""
    episode: str | None = None


@dataclass
class RobotEvaluation:
    run_dir: str
    task: str
    rollouts: list[RobotRollout] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        if not self.rollouts:
            return 0.0
        return sum(r.success for r in self.rollouts) / len(self.rollouts)

    def to_dict(self) -> dict[str, object]:
        return {
            "run_dir": self.run_dir,
            "task": self.task,
            "success_rate": self.success_rate,
            "rollouts": [asdict(r) for r in self.rollouts],
        }


def run_policy_rollout(
    loop: TeleopLoop,
    leader: PolicyLeader,
    max_duration_s: float,
    stop_requested: Callable[[], bool] = lambda: False,
) -> tuple[float, str]:
    """Engage the policy from where the robot stands and run until done; returns
    (duration in s, what ended it). The robot holds at the end.

    Raises:
        control.safety.EngageRefused: the policy's first target is too far from the
            robot's pose (named joint), or a fault is still latched.
    """
    if max_duration_s <= 0:
        raise ValueError("max_duration_s must be > 0")
    rate = loop.config.rate_hz
    leader.connect()  # fresh ensemble
    loop.run(lambda: False, max_ticks=loop.tick_count + 1)  # the policy's first target
    loop.engage()
    start = loop.tick_count
    limit = start + max(1, round(max_duration_s * rate))

    def done() -> bool:
        return stop_requested() or not loop.engaged

    try:
        loop.run(done, max_ticks=limit)
    finally:
        fault = loop.safety.fault
        loop.disengage()
    duration = (loop.tick_count - start) / rate
    if fault:
        return duration, f"fault: {fault}"
    if loop.tick_count >= limit:
        return duration, "time limit"
    return duration, "operator"


def evaluate_on_robot(
    loop: TeleopLoop,
    leader: PolicyLeader,
    run_dir: str | Path,
    task: str,
    rollouts: int,
    max_duration_s: float,
    wait_for_start: Callable[[int], None],
    judge: Callable[[RobotRollout], bool],
    recorder: EpisodeRecorder | None = None,
    record_dir: str | Path | None = None,
    stop_event: threading.Event | None = None,
) -> RobotEvaluation:
    """``rollouts`` labelled rollouts; ``recorder`` (attached to the loop) keeps each one.

    ``wait_for_start(i)`` returns when the scene is reset; ``judge(rollout)`` returns the
    experimenter's verdict. ``stop_event`` set from another thread ends a rollout early.
    """
    if rollouts < 1:
        raise ValueError("rollouts must be >= 1")
    result = RobotEvaluation(run_dir=str(run_dir), task=task)
    stop = stop_event or threading.Event()
    for i in range(rollouts):
        wait_for_start(i)
        stop.clear()
        if recorder is not None and record_dir is not None:
            recorder.start(record_dir, {"task": task, "operator": "policy", "run": str(run_dir)})
        try:
            duration, ended_by = run_policy_rollout(loop, leader, max_duration_s, stop.is_set)
        except BaseException:
            if recorder is not None and recorder.recording:
                recorder.discard()
            raise
        rollout = RobotRollout(index=i, success=False, duration_s=duration, ended_by=ended_by)
        rollout.success = bool(judge(rollout))
        if recorder is not None and recorder.recording:
            rollout.episode = recorder.stop(rollout.success, {"ended_by": ended_by})["path"]
        result.rollouts.append(rollout)
    return result
