"""Scripted operator for Nut Assembly: pinch the handle from above, carry, drop over the peg.

Phases: ``reach`` (above the handle) → ``descend`` → ``close`` → ``lift`` → ``carry``
(over the peg) → ``align`` (servo the nut's centre over the peg axis) → ``lower`` →
``release`` → ``retreat`` → ``done``. A grasp that fails (the nut does not rise with the
hand, or the fingers close on nothing) goes to ``regrasp`` (open, rise) and back to
``reach`` with the nut's new pose; so does a nut dropped on the way or left beside the
peg. Some first grasps are deliberately placed too high (``ExpertConfig.miss_probability``)
so a dataset holds recoveries as a person's would.

The expert reads the scene only through ``task.targets``/``task.metrics`` and the
follower's joints; it acts only through the hand target it returns.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Unpack

import numpy as np

from gelloforce.sim.experts.base import ExpertConfig, ExpertParts, ScriptedExpert
from gelloforce.sim.experts.trajectory import Pose, axis_rotation

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig

DOWN = np.array([0.0, 0.0, -1.0])
UP = -DOWN
#: Tool y axis at the Panda's ready pose (world frame): the fingers close along it.
HOME_CLOSING_AXIS = np.array([0.0, -1.0, 0.0])

CLOSE_TIME_S = 0.6
"""Time for the fingers to close on the handle (they travel ~1 cm at the sim's gains)."""
OPEN_TIME_S = 0.5
MIN_RISE_M = 0.025
"""After lifting, a held nut's underside is at least this far above the table."""
JUDGE_RISE_M = 0.05
"""The grasp is judged once the measured TCP is this far above where it closed."""
EMPTY_GRIP = 0.74
"""Follower gripper reading above this: the fingers met each other, nothing is held.
On the 30 mm handle they stop at ~0.62."""


class NutAssemblyExpert(ScriptedExpert):
    """Top-down pinch of the nut's handle, carried level onto the peg."""

    task_name: ClassVar[str] = "nut_assembly"
    first_phase: ClassVar[str] = "start"

    def __init__(self, config: ExpertConfig | None = None, **kwargs: Unpack[ExpertParts]) -> None:
        super().__init__(config or ExpertConfig(max_duration_s=45.0), **kwargs)

    def plan(self, rig: SimRig) -> None:
        rng = self._rng
        self.handlers = {
            "start": self._start,
            "reach": self._reach,
            "descend": self._descend,
            "close": self._close,
            "lift": self._lift,
            "regrasp": self._regrasp,
            "carry": self._carry,
            "align": self._align,
            "lower": self._lower,
            "release": self._release,
            "retreat": self._retreat,
            "done": _idle,
            "gave_up": _idle,
        }
        self.attempts = 0
        self.pregrasp_height_m = float(self.draw(0.08, 0.13))
        self.lift_height_m = float(self.draw(0.14, 0.17))
        self.hover_clearance_m = float(self.draw(0.02, 0.04))
        self.drop_height_m = float(self.draw(0.008, 0.02))
        self.retreat_height_m = float(self.draw(0.08, 0.12))
        self.plan_miss = bool(rng.random() < self.config.miss_probability)
        self.log.planted_miss = self.plan_miss
        self._nut_in_tcp = np.zeros(3)
        self._close_z_m = 0.0

    # --- geometry ---------------------------------------------------------------------
    def _targets(self, rig: SimRig) -> dict[str, np.ndarray]:
        return rig.task.targets(rig.follower.model, rig.follower.data)

    def _metrics(self, rig: SimRig) -> dict[str, float]:
        return rig.task.metrics(rig.follower.model, rig.follower.data)

    def _grasp_pose(self, rig: SimRig) -> Pose:
        """Fingers across the handle, pointing down, at the handle's centre (with jitter)."""
        t = self._targets(rig)
        closing = np.asarray(t["grasp_closing_axis"], dtype=float)
        if closing @ HOME_CLOSING_AXIS < 0.0:  # the finger direction nearer the wrist's home
            closing = -closing
        closing = axis_rotation(UP, float(self.draw(-0.05, 0.05))) @ closing
        rot = np.column_stack([np.cross(closing, DOWN), closing, DOWN])
        along = np.asarray(t["handle_axis"], dtype=float)
        pos = t["handle_pos"] + float(self.draw(-0.006, 0.006)) * along
        pos = pos + np.array([0.0, 0.0, float(self.draw(-0.002, 0.004))])
        if self.plan_miss and self.attempts == 0:
            pos = pos + np.array([0.0, 0.0, 0.04])  # closes above the handle: a miss
        return Pose(pos, rot)

    # --- phases -----------------------------------------------------------------------
    def _start(self, sample: LoopSample, rig: SimRig) -> None:
        if not sample.engaged:
            return
        self.pause(0.2, 0.6)  # the operator settles their grip before moving
        self._go_reach(rig)

    def _go_reach(self, rig: SimRig) -> None:
        self._grasp = self._grasp_pose(rig)
        jitter = np.append(self.draw(-0.01, 0.01, 2), self.pregrasp_height_m)
        self.move_to(self._grasp.translated(jitter))
        self.enter("reach")

    def _reach(self, sample: LoopSample, rig: SimRig) -> None:
        if self.motion_finished():
            self.pause()
            self.move_to(self._grasp, speed_scale=0.5)
            self.enter("descend")

    def _descend(self, sample: LoopSample, rig: SimRig) -> None:
        if self.settled(sample):
            self.gripper = 1.0
            self.enter("close")

    def _close(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= CLOSE_TIME_S:
            self._close_z_m = float(self.tcp_pose(sample).pos[2])
            self.move_to(self.pose_cmd.translated(self.lift_height_m * UP), speed_scale=0.7)
            self.enter("lift")

    def _lift(self, sample: LoopSample, rig: SimRig) -> None:
        # Judge the grasp once the follower's hand has risen a few centimetres.
        risen_m = float(self.tcp_pose(sample).pos[2]) - self._close_z_m
        if risen_m < JUDGE_RISE_M and not self.motion_finished():
            return
        held = self._metrics(rig)["nut_height_above_table_m"] > MIN_RISE_M
        if not held or sample.gripper_follower > EMPTY_GRIP:
            self._start_regrasp()
            return
        if self.motion_finished():
            self._remember_hold(sample, rig)
            self.move_to(self._hover_pose(rig, sample))
            self.enter("carry")

    def _remember_hold(self, sample: LoopSample, rig: SimRig) -> None:
        tcp = self.tcp_pose(sample)
        nut = self._targets(rig)["nut_pos"]
        self._nut_in_tcp = tcp.rot.T @ (nut - tcp.pos)

    def _hover_pose(self, rig: SimRig, sample: LoopSample) -> Pose:
        """TCP pose that puts the held nut's centre above the peg top."""
        t = self._targets(rig)
        geo = rig.task.config.geometry
        rot = self.pose_cmd.rot
        nut_goal = t["peg_top"] + (self.hover_clearance_m + geo.ring_half_height_m) * UP
        return Pose(nut_goal - rot @ self._nut_in_tcp, rot)

    def _dropped(self, rig: SimRig) -> bool:
        return self._metrics(rig)["nut_height_above_table_m"] < MIN_RISE_M * 0.5

    def _carry(self, sample: LoopSample, rig: SimRig) -> None:
        if self._dropped(rig):
            self._start_regrasp()
        elif self.motion_finished():
            self._motion = None
            self.enter("align")

    def _align(self, sample: LoopSample, rig: SimRig) -> None:
        """Nudge the hand until the nut's measured centre is over the peg's axis."""
        if self._dropped(rig):
            self._start_regrasp()
            return
        t = self._targets(rig)
        error = t["peg_top"][:2] - t["nut_pos"][:2]
        step = np.clip(0.08 * error, -0.002, 0.002)  # per tick, a gentle visual servo
        self._pose_cmd = self.pose_cmd.translated(np.append(step, 0.0))
        if float(np.linalg.norm(error)) < 0.003 or self.phase_time_s > 3.0:
            geo = rig.task.config.geometry
            lowered_center = rig.task.table_top_z + geo.ring_half_height_m + self.drop_height_m
            dz = lowered_center - float(t["nut_pos"][2])
            self.move_to(self.pose_cmd.translated(dz * UP), speed_scale=0.4)
            self.enter("lower")

    def _lower(self, sample: LoopSample, rig: SimRig) -> None:
        # The deterministic expert lets go when the planned lowering ends rather than
        # after the follower has come to rest over the peg: a rest whose end nothing
        # observable announces is where policies stop (see the door's pre-grasp point).
        ready = self.motion_finished() if not self.config.vary else self.settled(sample)
        if ready:
            self.pause()
            self.gripper = 0.0
            self.enter("release")

    def _release(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S:
            self.move_to(self.pose_cmd.translated(self.retreat_height_m * UP), speed_scale=0.6)
            self.enter("retreat")

    def _retreat(self, sample: LoopSample, rig: SimRig) -> None:
        if not self.motion_finished():
            return
        model, data = rig.follower.model, rig.follower.data
        if rig.task.success(model, data, gripper_open=True):
            self.finish()
        elif self.phase_time_s > 1.5 + self._motion_duration():
            self._start_regrasp()  # the nut missed the peg: pick it up again

    def _motion_duration(self) -> float:
        return 0.0 if self._motion is None else self._motion.duration_s

    def _start_regrasp(self) -> None:
        self.attempts += 1
        self.log.recoveries += 1
        if self.attempts > self.config.max_retries:
            self.gripper = 0.0
            self.finish(gave_up=True)
            return
        self.gripper = 0.0
        self.move_to(self.pose_cmd.translated(0.05 * UP), speed_scale=0.5)
        self.enter("regrasp")

    def _regrasp(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S and self.motion_finished():
            self.pause()
            self._go_reach(rig)


def _idle(sample: LoopSample, rig: SimRig) -> None:
    """Terminal phases: hold still."""
