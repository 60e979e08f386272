"""Scripted operator for Door Opening: pinch the lever from the front, turn it, pull the door.

The lever is grasped with the hand pointing into the door and the fingers closing across
the lever (vertically at rest), so turning it is a matter of geometry, not friction: the
fingers above and below the lever carry it round its spindle while the TCP follows the
same arc. Once the handle is past the latch's release angle, the grasp is carried about
the door's hinge, so hand and lever move as one rigid body with the door.

Phases: ``reach`` (in front of the lever) → ``insert`` → ``close`` → ``turn`` → ``pull``
→ ``release`` → ``retreat`` → ``done``. If the lever slips out of the fingers (the
measured TCP drifts away from the lever) the expert goes to ``regrasp``: it opens, backs
off and re-approaches the lever where it now is, turns again if the door re-latched,
and carries on pulling.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Unpack

import numpy as np

from gelloforce.sim.experts.base import ExpertConfig, ExpertParts, ScriptedExpert
from gelloforce.sim.experts.trajectory import Pose

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig

UP = np.array([0.0, 0.0, 1.0])
APPROACH_GRIPPER = 0.45
"""Trigger while approaching: fingers half open, so the one that passes behind the
lever keeps clear of the door panel (3 cm behind the lever)."""
CLOSE_TIME_S = 0.6
TURN_CLEARANCE_RAD = 0.1
"""Handle turned this far past the latch's release angle before pulling: with less, the
lever's spring and the grip's compliance let the bolt drop back onto the strike."""
OPEN_TIME_S = 0.4
OPEN_GOAL_RAD = (0.44, 0.48)
"""How far the expert swings the door open (the task succeeds at 0.3 rad). Well past the
threshold: a policy undershoots the demonstrated pull (with the goal at 0.34-0.38 rad,
every failed rollout of the diagnostic learner stopped at 96-100 % of 0.3 rad), so the
demonstrations carry the margin the policy loses."""
SLIP_DISTANCE_M = 0.02
"""The lever's grasp point this much further from the measured TCP than when the fingers
closed on it: the lever has slipped out of the grasp."""
MISSED_DISTANCE_M = 0.025
"""Right after closing, a TCP this far from the grasp point has closed beside the lever."""

#: The deterministic expert's one branch: the configuration the full candidate search
#: picks for a door at the middle of its range (the commonest of the four it found).
REFERENCE_PREGRASP_Q_RAD = (-1.25, -1.32, 1.65, -2.55, 2.41, 2.46, 1.16)
REFERENCE_TILT_RAD = 0.6
REFERENCE_CLOSING_SIGN = -1.0


class DoorOpeningExpert(ScriptedExpert):
    """Front pinch of the lever, turned about the spindle, then pulled about the hinge."""

    task_name: ClassVar[str] = "door_opening"
    first_phase: ClassVar[str] = "start"

    def __init__(self, config: ExpertConfig | None = None, **kwargs: Unpack[ExpertParts]) -> None:
        super().__init__(config or ExpertConfig(max_duration_s=40.0), **kwargs)

    def plan(self, rig: SimRig) -> None:
        rng = self._rng
        self.handlers = {
            "start": self._start,
            "reach": self._reach,
            "insert": self._insert,
            "close": self._close,
            "turn": self._turn,
            "pull": self._pull,
            "regrasp": self._regrasp,
            "release": self._release,
            "retreat": self._retreat,
            "done": _idle,
            "gave_up": _idle,
        }
        self.attempts = 0
        self._held_offset_m = 0.0
        self.standoff_m = float(self.draw(0.08, 0.12))
        self.insert_depth_m = float(self.draw(0.0, 0.008))
        self.turn_margin_rad = float(self.draw(0.3, 0.4))
        self.open_goal_rad = float(self.draw(OPEN_GOAL_RAD[0], OPEN_GOAL_RAD[1]))
        self.turn_time_s = float(self.draw(1.2, 1.8)) / self.speed_factor
        self.pull_time_s = float(self.draw(2.2, 3.2)) / self.speed_factor
        self.plan_miss = bool(rng.random() < self.config.miss_probability)
        self.log.planted_miss = self.plan_miss
        self.tilt_rad, self.closing_sign = 0.5, 1.0
        self.q_pregrasp = np.zeros(7)
        self._choose_branch(rig)

    # --- geometry ---------------------------------------------------------------------
    def _targets(self, rig: SimRig) -> dict[str, np.ndarray]:
        return rig.task.targets(rig.follower.model, rig.follower.data)

    def _grasp_pose(
        self, rig: SimRig, tilt_rad: float | None = None, sign: float | None = None
    ) -> Pose:
        """TCP on the lever's grasp point, pointing into the door and tilted down by
        ``tilt_rad``, fingers closing across the lever (one above it, one below)."""
        t = self._targets(rig)
        tilt = self.tilt_rad if tilt_rad is None else tilt_rad
        sign = self.closing_sign if sign is None else sign
        into = -np.asarray(t["door_normal"], dtype=float)
        press = np.asarray(t["handle_press_dir"], dtype=float)  # down, turned with the lever
        approach = np.cos(tilt) * into + np.sin(tilt) * press
        approach /= np.linalg.norm(approach)
        closing = sign * np.cross(np.asarray(t["lever_dir"], dtype=float), approach)
        closing /= np.linalg.norm(closing)
        rot = np.column_stack([np.cross(closing, approach), closing, approach])
        return Pose(t["handle_pos"] + self.insert_depth_m * approach, rot)

    def _choose_branch(self, rig: SimRig) -> None:
        """Pick approach tilt, finger direction and arm configuration for the episode.

        Pointing the hand at a lever 16 cm above the table is awkward for a Panda (the
        wrist joint 6 nears its lower limit). A deterministic expert (the default) uses
        one branch for every door pose: tilt :data:`REFERENCE_TILT_RAD`, fingers
        :data:`REFERENCE_CLOSING_SIGN`, IK seeded from and pulled toward
        :data:`REFERENCE_PREGRASP_Q_RAD`, so pre-grasp postures vary smoothly with the
        door's pose. (The first expert chose the best-scoring of 18 candidates per
        episode, which put the arm in one of four configurations depending on the sign of
        the door's yaw; a policy trained on those averages them and reaches nowhere.)

        With ``config.vary`` each candidate (three tilts, both finger directions, three
        seed postures) is walked through the whole task (pre-grasp, grasp, lever turned,
        door pulled open) and the one that stays furthest inside the joint limits wins.
        The arm then moves to its pre-grasp configuration in joint space.
        """
        from gelloforce.control.follower.panda_constants import HOME_Q_RAD

        if self.config.vary:
            home = np.asarray(HOME_Q_RAD, dtype=float)
            seeds = [home]
            for q5 in (2.6, -2.6):
                flipped = home.copy()
                flipped[4], flipped[5] = q5, 2.4
                seeds.append(flipped)
            jitter = float(self.draw(-0.05, 0.05))
            tilts: tuple[float, ...] = (0.35 + jitter, 0.5 + jitter, 0.65 + jitter)
            signs: tuple[float, ...] = (1.0, -1.0)
        else:
            seeds = [np.asarray(REFERENCE_PREGRASP_Q_RAD, dtype=float)]
            self.set_rest_posture(seeds[0])
            tilts, signs = (REFERENCE_TILT_RAD,), (REFERENCE_CLOSING_SIGN,)
        best_score = -np.inf
        for tilt in tilts:
            for sign in signs:
                for seed in seeds:
                    q, score = self._walk_task(rig, tilt, sign, seed)
                    if score > best_score:
                        best_score = score
                        self.tilt_rad, self.closing_sign = tilt, sign
                        self.q_pregrasp = q
        self.branch_score = float(best_score)

    def _walk_task(
        self, rig: SimRig, tilt: float, sign: float, seed: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """Pre-grasp joints of a candidate branch, and its worst joint-limit margin (rad)
        over the whole task minus a penalty for poses the IK cannot reach."""
        from gelloforce.control.follower.panda_constants import Q_MAX_RAD, Q_MIN_RAD

        t = self._targets(rig)
        turn = float(t["latch_release_rad"]) + self.turn_margin_rad
        grasp = self._grasp_pose(rig, tilt, sign)
        pre = grasp.translated(-self.standoff_m * grasp.rot[:, 2])
        turned = [
            grasp.rotated_about(t["handle_axis"], t["spindle_pos"], turn * k / 4)
            for k in range(1, 5)
        ]
        pulled = [
            turned[-1].rotated_about(t["hinge_axis"], t["hinge_pos"], self.open_goal_rad * k / 4)
            for k in range(1, 5)
        ]
        first = self.solve_ik(pre, seed, rounds=8)
        q, score = first.q_rad, np.inf
        for pose in [pre, grasp, *turned, *pulled]:
            result = self.solve_ik(pose, q, rounds=2)
            q = result.q_rad
            margin = float(np.min(np.minimum(q - Q_MIN_RAD, Q_MAX_RAD - q)))
            error = result.position_error_m + 0.1 * result.rotation_error_rad
            score = min(score, margin - 20.0 * error)
        return first.q_rad, score

    def _grasp_offset_m(self, sample: LoopSample, rig: SimRig) -> float:
        grasp = self._targets(rig)["handle_pos"]
        return float(np.linalg.norm(self.tcp_pose(sample).pos - grasp))

    def _slipped(self, sample: LoopSample, rig: SimRig) -> bool:
        return self._grasp_offset_m(sample, rig) > self._held_offset_m + SLIP_DISTANCE_M

    # --- phases -----------------------------------------------------------------------
    def _start(self, sample: LoopSample, rig: SimRig) -> None:
        if not sample.engaged:
            return
        self.pause(0.2, 0.6)
        self._go_reach(rig)

    def _go_reach(self, rig: SimRig) -> None:
        self._grasp = self._grasp_pose(rig)
        if self.plan_miss and self.attempts == 0:
            # A misjudged reach: the hand closes above the lever and comes away empty.
            self._grasp = self._grasp.translated(0.035 * UP)
        self.gripper = APPROACH_GRIPPER
        if self.attempts == 0:
            self.move_joints(self.q_pregrasp)  # to the chosen arm configuration
            self.set_rest_posture(self.q_pregrasp)
        else:
            jitter = self.draw(-0.008, 0.008, 3)
            back = -self.standoff_m * self._grasp.rot[:, 2]
            self.move_to(self._grasp.translated(back + jitter))
        self.enter("reach")

    def _reach(self, sample: LoopSample, rig: SimRig) -> None:
        # The deterministic expert flows through the pre-grasp point: it starts inserting
        # when the planned motion ends instead of waiting for the follower to come to
        # rest there. A rest in free space is a state whose next action nothing in the
        # observation tells apart from "arriving" (a policy trained with it stopped 9 cm
        # in front of the lever in 4 of 10 rollouts); the insert starts from the planned
        # pose, so the follower's lag is absorbed on the way in.
        ready = self.motion_finished() if not self.config.vary else self.settled(sample)
        if ready:
            self.pause()
            self.move_to(self._grasp, speed_scale=0.3)
            self.enter("insert")

    def _insert(self, sample: LoopSample, rig: SimRig) -> None:
        if self.settled(sample):
            self.gripper = 1.0
            self.enter("close")

    def _close(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s < CLOSE_TIME_S:
            return
        t = self._targets(rig)
        self._held_offset_m = self._grasp_offset_m(sample, rig)
        if self._held_offset_m > MISSED_DISTANCE_M:
            self._start_regrasp(rig)
        elif float(t["latched"]) > 0.5:
            turn = float(t["latch_release_rad"]) + self.turn_margin_rad - float(t["handle_rad"])
            self.move_arc(t["handle_axis"], t["spindle_pos"], turn, self.turn_time_s)
            self.enter("turn")
        else:
            self._go_pull(rig)

    def _turn(self, sample: LoopSample, rig: SimRig) -> None:
        t = self._targets(rig)
        if self._slipped(sample, rig):
            self._start_regrasp(rig)
        elif self.motion_finished() and (
            float(t["handle_rad"]) > float(t["latch_release_rad"]) + TURN_CLEARANCE_RAD
            or self.phase_time_s > self.turn_time_s + 1.5
        ):
            self._go_pull(rig)

    def _go_pull(self, rig: SimRig) -> None:
        t = self._targets(rig)
        swing = self.open_goal_rad - float(t["hinge_rad"])
        self.move_arc(t["hinge_axis"], t["hinge_pos"], swing, self.pull_time_s * swing / 0.36)
        self.enter("pull")

    def _pull(self, sample: LoopSample, rig: SimRig) -> None:
        t = self._targets(rig)
        opened = float(t["hinge_rad"]) >= self.open_goal_rad - 0.01
        past_success = float(t["hinge_rad"]) >= float(t["success_hinge_rad"]) + 0.01
        slipped = self._slipped(sample, rig)
        if (
            opened
            or (slipped and past_success)
            or (
                self._motion is not None
                and self.motion_finished()
                and self.phase_time_s > self._motion.duration_s + 1.0
            )
        ):
            self.pause()
            self.gripper = 0.0
            self.enter("release")
        elif slipped:
            self._start_regrasp(rig)

    def _release(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S:
            back = -0.08 * self.pose_cmd.rot[:, 2]
            self.move_to(self.pose_cmd.translated(back), speed_scale=0.6)
            self.enter("retreat")

    def _retreat(self, sample: LoopSample, rig: SimRig) -> None:
        if not self.motion_finished():
            return
        model, data = rig.follower.model, rig.follower.data
        if rig.task.success(model, data):
            self.finish()
        else:
            self._start_regrasp(rig)  # not open far enough: take the lever again

    def _start_regrasp(self, rig: SimRig) -> None:
        self.attempts += 1
        self.log.recoveries += 1
        self.gripper = 0.0
        if self.attempts > self.config.max_retries:
            self.finish(gave_up=True)
            return
        self.move_to(self.pose_cmd.translated(-0.06 * self.pose_cmd.rot[:, 2]), speed_scale=0.5)
        self.enter("regrasp")

    def _regrasp(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= OPEN_TIME_S and self.motion_finished():
            self.pause()
            self._go_reach(rig)


def _idle(sample: LoopSample, rig: SimRig) -> None:
    """Terminal phases: hold still."""
