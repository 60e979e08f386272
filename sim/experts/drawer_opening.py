"""Scripted operator for Drawer Opening: pinch the handle bar from above, pull the drawer out.

The bar is grasped top-down with the fingers closing along the pull direction (one in
front of the bar, one between the bar and the drawer front), so the pull presses the
back finger against the bar: the drawer follows by contact, not by friction.

Phases: ``reach`` (above the bar) → ``descend`` → ``close`` → ``pull`` → ``release``
→ ``retreat`` → ``done``. The grasp is judged the way an operator judges it: while the
hand moves back, does the drawer come with it? If the hand has pulled
:data:`JUDGE_PULL_M` and the drawer is still shut, or the bar later slips out of the
fingers, the expert goes to ``regrasp``: it opens, rises and takes the bar again where
it now is. ``ExpertConfig.miss_probability`` plants a miss on purpose: the first grasp
closes :data:`PLANTED_MISS_HEIGHT_M` above the bar, on air, which looks like a good
grasp to a camera but feels no resistance on the pull (``ExpertLog.planted_miss``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Unpack

import numpy as np

from gelloforce.sim.experts.base import ExpertConfig, ExpertParts, ScriptedExpert
from gelloforce.sim.experts.trajectory import Pose

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig

DOWN = np.array([0.0, 0.0, -1.0])
UP = -DOWN
APPROACH_GRIPPER = 0.3
"""Trigger while descending: the fingers open ~5 cm, clear of the bar and the front."""
CLOSE_TIME_S = 0.6
OPEN_TIME_S = 0.4
GRASP_DEPTH_M = 0.005
"""TCP this far below the bar's axis, so the finger pads cover the bar."""
PLANTED_MISS_HEIGHT_M = 0.04
"""A planted miss closes this far above the bar: the closed fingertips (which reach
~1.5 cm below the TCP) pass 1.5 cm over its top and never drag on it. From the scene
camera at 48x64 the miss differs from a good grasp by less than two good grasps of
chests placed a few cm apart do."""
JUDGE_PULL_M = 0.03
"""The grasp is judged once the measured TCP has moved this far along the pull."""
FOLLOW_MIN_M = 0.01
"""A drawer opened less than this after the judging pull did not follow the hand."""
SLIP_DISTANCE_M = 0.02
"""The bar this much further from the measured TCP than when the fingers closed: it
slipped out of the grasp."""
OPEN_GOAL_M = 0.20
"""How far the expert pulls (success at 0.15 m): margin for a policy's undershoot."""
PULL_OVERSHOOT_M = 0.04
"""The hand's plan runs this far past the goal: against the slide's friction the
follower trails its target by a few cm, and an operator pulls until the drawer is out,
not until the hand has moved a set distance."""


class DrawerOpeningExpert(ScriptedExpert):
    """Top-down pinch across the handle bar, then a straight pull along the slide."""

    task_name: ClassVar[str] = "drawer_opening"
    first_phase: ClassVar[str] = "start"

    def __init__(self, config: ExpertConfig | None = None, **kwargs: Unpack[ExpertParts]) -> None:
        super().__init__(config or ExpertConfig(max_duration_s=40.0), **kwargs)

    def plan(self, rig: SimRig) -> None:
        self.handlers = {
            "start": self._start,
            "reach": self._reach,
            "descend": self._descend,
            "close": self._close,
            "pull": self._pull,
            "regrasp": self._regrasp,
            "release": self._release,
            "retreat": self._retreat,
            "done": _idle,
            "gave_up": _idle,
        }
        self.attempts = 0
        self.pregrasp_height_m = float(self.draw(0.07, 0.11))
        self.pull_time_s = float(self.draw(2.2, 3.0)) / self.speed_factor
        self.plan_miss = bool(self._rng.random() < self.config.miss_probability)
        self.log.planted_miss = self.plan_miss
        self._close_tcp = np.zeros(3)
        self._held_offset_m = 0.0
        self._opening_at_close_m = 0.0

    # --- geometry ---------------------------------------------------------------------
    def _targets(self, rig: SimRig) -> dict[str, np.ndarray]:
        return rig.task.targets(rig.follower.model, rig.follower.data)

    def _grasp_pose(self, rig: SimRig) -> Pose:
        """Pointing down at the bar's middle, fingers closing along the pull; a planted
        miss (first attempt only) is the same pose raised above the bar."""
        t = self._targets(rig)
        closing = -np.asarray(t["pull_dir"], dtype=float)
        rot = np.column_stack([np.cross(closing, DOWN), closing, DOWN])
        along = np.asarray(t["handle_axis"], dtype=float)
        pos = t["handle_pos"] - GRASP_DEPTH_M * UP + float(self.draw(-0.008, 0.008)) * along
        if self.plan_miss and self.attempts == 0:
            pos = pos + PLANTED_MISS_HEIGHT_M * UP
        return Pose(pos, rot)

    def _pulled_m(self, sample: LoopSample, rig: SimRig) -> float:
        """How far the measured TCP has moved along the pull since the fingers closed."""
        pull = np.asarray(self._targets(rig)["pull_dir"], dtype=float)
        return float((self.tcp_pose(sample).pos - self._close_tcp) @ pull)

    def _bar_offset_m(self, sample: LoopSample, rig: SimRig) -> float:
        bar = self._targets(rig)["handle_pos"]
        return float(np.linalg.norm(self.tcp_pose(sample).pos - bar))

    def _opening_m(self, rig: SimRig) -> float:
        return float(self._targets(rig)["opening_m"])

    # --- phases -----------------------------------------------------------------------
    def _start(self, sample: LoopSample, rig: SimRig) -> None:
        if not sample.engaged:
            return
        self.pause(0.2, 0.6)
        self._go_reach(rig)

    def _go_reach(self, rig: SimRig) -> None:
        self._grasp = self._grasp_pose(rig)
        self.gripper = APPROACH_GRIPPER
        jitter = np.append(self.draw(-0.01, 0.01, 2), self.pregrasp_height_m)
        self.move_to(self._grasp.translated(jitter))
        self.enter("reach")

    def _reach(self, sample: LoopSample, rig: SimRig) -> None:
        if self.motion_finished():
            self.pause()
            self.move_to(self._grasp, speed_scale=0.4)
            self.enter("descend")

    def _descend(self, sample: LoopSample, rig: SimRig) -> None:
        if self.settled(sample):
            self.gripper = 1.0
            self.enter("close")

    def _close(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s < CLOSE_TIME_S:
            return
        self._close_tcp = self.tcp_pose(sample).pos.copy()
        self._held_offset_m = self._bar_offset_m(sample, rig)
        self._opening_at_close_m = self._opening_m(rig)
        t = self._targets(rig)
        travel = max(OPEN_GOAL_M - float(t["opening_m"]), 0.02) + PULL_OVERSHOOT_M
        duration = self.pull_time_s * travel / OPEN_GOAL_M
        pull = np.asarray(t["pull_dir"], dtype=float)
        self.move_to(self.pose_cmd.translated(travel * pull), duration_s=duration)
        self.enter("pull")

    def _pull(self, sample: LoopSample, rig: SimRig) -> None:
        opening = self._opening_m(rig)
        followed = opening - self._opening_at_close_m >= FOLLOW_MIN_M
        if not followed and self._pulled_m(sample, rig) >= JUDGE_PULL_M:
            self._start_regrasp()  # the hand came back, the drawer did not: a miss
            return
        goal = float(self._targets(rig)["success_opening_m"])
        slipped = self._bar_offset_m(sample, rig) > self._held_offset_m + SLIP_DISTANCE_M
        if opening >= OPEN_GOAL_M - 0.01 or (slipped and opening >= goal + 0.01):
            self.gripper = 0.0
            self.enter("release")
        elif slipped:
            self._start_regrasp()
        elif self.motion_finished() and self.phase_time_s > self.pull_time_s + 1.5:
            self.gripper = 0.0  # stuck short of the goal: let go and look again
            self.enter("release")

    def _release(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S:
            self.move_to(self.pose_cmd.translated(0.08 * UP), speed_scale=0.6)
            self.enter("retreat")

    def _retreat(self, sample: LoopSample, rig: SimRig) -> None:
        if not self.motion_finished():
            return
        if rig.task.success(rig.follower.model, rig.follower.data):
            self.finish()
        else:
            self._start_regrasp()  # not open far enough: take the bar again

    def _start_regrasp(self) -> None:
        self.attempts += 1
        self.log.recoveries += 1
        self.gripper = 0.0
        if self.attempts > self.config.max_retries:
            self.finish(gave_up=True)
            return
        self.move_to(self.pose_cmd.translated(0.05 * UP), speed_scale=0.5)
        self.enter("regrasp")

    def _regrasp(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S and self.motion_finished():
            self.pause()
            self._go_reach(rig)


def _idle(sample: LoopSample, rig: SimRig) -> None:
    """Terminal phases: hold still."""
