"""Scripted operator for Whiteboard Erasing: press the eraser on the board and wipe the
mark off in back-and-forth strokes, judging each pass by the force it felt.

The eraser is in the gripper from the start. Phases: ``start`` → ``grip`` (fingers on
the handle) → ``reach`` (above the first stroke) → ``tare`` (zero the force estimate in
free air) → ``descend`` (until the estimated force says the felt is on the board) →
``wipe`` (strokes along the board's x over the mark, one row or two, out and back on
each, holding :class:`PressConfig.target_n` with a force loop) → ``lift`` → ``retreat``
→ ``done``.

A pass is judged by force alone: it counts if the estimated press force was at least
:data:`GOOD_PRESS_N` for :data:`GOOD_SHARE` of the wiping time. A pass that did not
press (it lifted off, or skimmed the board) is followed by ``rewipe``: back to the first
stroke, tare, descend and wipe again. The expert never looks at the ink: a person would
see the board once the eraser is off it, but while it is on the mark the mark is hidden
from both cameras, and the cue a policy can act on at that moment is the force.

``ExpertConfig.miss_probability`` plants a miss: the first pass holds the felt
:data:`SKIM_HEIGHT_M` above the board (it wipes air), which looks like a real pass to
the cameras, erases nothing, and feels like nothing (``ExpertLog.planted_miss``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Unpack

import numpy as np

from gelloforce.control.follower.panda_constants import FINGER_OPEN_M
from gelloforce.sim.experts.base import ExpertConfig, ExpertParts, ScriptedExpert
from gelloforce.sim.experts.press import PressConfig, PressLoop, PressPath, tcp_wrench
from gelloforce.sim.experts.trajectory import LinePath, Motion, Pose

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig

HOVER_M = 0.05
"""Reach height of the felt above the board."""
APPROACH_M = 0.02
"""Height of the felt above the board where the descent starts (after taring)."""
SKIM_HEIGHT_M = 0.004
"""A planted miss wipes with the felt this far above the board."""
TARE_S = 0.4
GRIP_S = 0.6
SETTLE_S = 0.4
"""Time pressing in place before the first stroke, for the force loop to settle."""
WIPE_SPEED_MPS = 0.08
STROKE_MARGIN_M = 0.012
"""The felt's middle goes this far past the mark's edges at each end of a stroke."""
ROW_OVERLAP_M = 0.01
"""Two rows reach this far past the mark's side edges with the felt's ends."""
DESCEND_TIMEOUT_S = 6.0
GOOD_PRESS_N = 5.0
GOOD_SHARE = 0.8


class WhiteboardErasingExpert(ScriptedExpert):
    """Top-down wipes over the mark with the felt pressed by a force loop."""

    task_name: ClassVar[str] = "whiteboard_erasing"
    first_phase: ClassVar[str] = "start"

    def __init__(
        self,
        config: ExpertConfig | None = None,
        press: PressConfig | None = None,
        **kwargs: Unpack[ExpertParts],
    ) -> None:
        super().__init__(config or ExpertConfig(max_duration_s=60.0), **kwargs)
        self.press = PressLoop(press)

    def plan(self, rig: SimRig) -> None:
        self.handlers = {
            "start": self._start,
            "grip": self._grip,
            "reach": self._reach,
            "rewipe": self._reach,
            "tare": self._tare,
            "descend": self._descend,
            "wipe": self._wipe,
            "lift": self._lift,
            "retreat": self._retreat,
            "done": _idle,
            "gave_up": _idle,
        }
        self.attempts = 0
        self.plan_miss = bool(self._rng.random() < self.config.miss_probability)
        self.log.planted_miss = self.plan_miss
        self.wipe_speed_mps = float(self.draw(0.8, 1.2)) * WIPE_SPEED_MPS * self.speed_factor
        self.press_log: list[float] = []
        """Estimated press force (N) at each tick of the current pass's strokes."""
        self.pass_forces: list[list[float]] = []
        """The press log of every finished pass."""
        self._bias = np.zeros(6)
        self._tare_samples: list[np.ndarray] = []
        self._strokes: list[np.ndarray] = []
        self._last_t_s = float(rig.follower.data.time)
        t = self._targets(rig)
        self._normal = np.asarray(t["board_normal"], dtype=float)
        self._surface_z = float(t["board_pos"] @ self._normal)
        self._face_offset = float(t["eraser_face_offset_m"])
        x_axis = np.asarray(t["board_x_axis"], dtype=float)
        down = -self._normal
        self._rot = np.column_stack([x_axis, np.cross(down, x_axis), down])
        self._waypoints = self._stroke_waypoints(t)

    # --- geometry ---------------------------------------------------------------------
    def _targets(self, rig: SimRig) -> dict[str, np.ndarray]:
        return rig.task.targets(rig.follower.model, rig.follower.data)

    def _stroke_waypoints(self, t: dict[str, np.ndarray]) -> list[np.ndarray]:
        """Felt positions on the board (world) the strokes run through, in order.

        Strokes run along the board's x (toward and away from the robot) with the felt's
        long side across them, over the mark's bounding box; a mark wider than the felt
        gets two rows."""
        x_axis = np.asarray(t["board_x_axis"], dtype=float)
        y_axis = np.cross(self._normal, x_axis)
        middle = np.asarray(t["mark_box_pos"], dtype=float)
        extent_x, extent_y = (float(v) for v in t["mark_extent_m"])
        half_y = float(t["eraser_half_m"][1])
        reach_x = 0.5 * extent_x + STROKE_MARGIN_M
        offset = 0.5 * extent_y + ROW_OVERLAP_M - half_y
        rows = [0.0] if offset <= 0.0 else [-offset, offset]
        points = []
        for row in rows:
            near = middle - reach_x * x_axis + row * y_axis
            far = middle + reach_x * x_axis + row * y_axis
            points += [near, far, near]
        return points

    def _felt_pose(self, felt_point: np.ndarray, height_m: float) -> Pose:
        """The TCP pose putting the felt's middle ``height_m`` above ``felt_point``."""
        pos = np.asarray(felt_point, dtype=float) + (height_m + self._face_offset) * self._normal
        return Pose(pos, self._rot)

    def press_n(self, sample: LoopSample, rig: SimRig) -> float:
        """Estimated force pressing the felt on the board (N), from ``tau_ext``, tared."""
        wrench = tcp_wrench(rig.follower.nominal_dynamics, sample.q_follower, sample.tau_ext)
        return float(-(wrench - self._bias)[:3] @ self._normal)

    def _tick_s(self) -> float:
        dt = max(self._t_s - self._last_t_s, 0.0)
        self._last_t_s = self._t_s
        return dt

    # --- phases -----------------------------------------------------------------------
    def _start(self, sample: LoopSample, rig: SimRig) -> None:
        if not sample.engaged:
            return
        width = float(self._targets(rig)["grip_width_m"])
        self.gripper = min(max(1.0 - 0.5 * width / FINGER_OPEN_M, 0.0), 1.0)
        self.pause(0.2, 0.6)
        self.enter("grip")

    def _grip(self, sample: LoopSample, rig: SimRig) -> None:
        if self.phase_time_s >= GRIP_S:
            self._go_above_start("reach")

    def _go_above_start(self, phase: str) -> None:
        jitter = np.append(self.draw(-0.01, 0.01, 2), 0.0)
        self.move_to(self._felt_pose(self._waypoints[0], HOVER_M).translated(jitter))
        self.enter(phase)

    def _reach(self, sample: LoopSample, rig: SimRig) -> None:
        if self.motion_finished():
            self.move_to(self._felt_pose(self._waypoints[0], APPROACH_M), speed_scale=0.5)
            self._tare_samples = []
            self.enter("tare")

    def _tare(self, sample: LoopSample, rig: SimRig) -> None:
        """Hold still in the air and take the force estimate's reading as zero."""
        if not self.settled(sample):
            return
        wrench = tcp_wrench(rig.follower.nominal_dynamics, sample.q_follower, sample.tau_ext)
        self._tare_samples.append(wrench)
        if len(self._tare_samples) * 0.02 < TARE_S:
            return
        self._bias = np.mean(self._tare_samples, axis=0)
        skim = self.plan_miss and self.attempts == 0
        self.press.start(-APPROACH_M, hold_depth_m=-SKIM_HEIGHT_M if skim else None)
        self.hold_correction = True
        self._tick_s()
        self._press_along([self._waypoints[0], self._waypoints[0]], duration_s=30.0)
        self.enter("descend")

    def _press_along(self, points: list[np.ndarray], duration_s: float) -> None:
        """A pressed motion between two felt points at the press loop's depth."""
        start = self._felt_pose(points[0], 0.0)
        end = self._felt_pose(points[1], 0.0)
        path = PressPath(LinePath(start, end), -self._normal, self.press.depth)
        self._motion = Motion(path, self._t_s, max(duration_s, self.config.min_motion_s))

    def _descend(self, sample: LoopSample, rig: SimRig) -> None:
        self.press.update(self.press_n(sample, rig), self._tick_s())
        if self.press.steady_s >= SETTLE_S:
            self.press_log = []
            self._strokes = list(self._waypoints)
            self._next_stroke()
            self.enter("wipe")
        elif self.phase_time_s > DESCEND_TIMEOUT_S:  # never met the board: a failed pass
            self.press_log = []
            self._judge_pass(rig)

    def _next_stroke(self) -> bool:
        """Start the next stroke; False when the pass's strokes are done."""
        if len(self._strokes) < 2:
            return False
        a, b = self._strokes[0], self._strokes[1]
        self._strokes.pop(0)
        length = float(np.linalg.norm(b - a))
        self._press_along([a, b], duration_s=1.5 * length / self.wipe_speed_mps)
        return True

    def _wipe(self, sample: LoopSample, rig: SimRig) -> None:
        force = self.press_n(sample, rig)
        self.press.update(force, self._tick_s())
        self.press_log.append(force)
        if self.motion_finished() and not self._next_stroke():
            self._judge_pass(rig)

    def _judge_pass(self, rig: SimRig) -> None:
        """Lift; the pass counts if it felt a firm press for most of the strokes."""
        log = np.asarray(self.press_log)
        self.pass_forces.append(list(self.press_log))
        pressed = log.size > 0 and float(np.mean(log >= GOOD_PRESS_N)) >= GOOD_SHARE
        self._pass_good = bool(pressed)
        self.move_to(self.pose_cmd.translated(HOVER_M * self._normal), speed_scale=0.5)
        self.enter("lift")

    def _lift(self, sample: LoopSample, rig: SimRig) -> None:
        if not self.motion_finished():
            return
        self.hold_correction = False
        if self._pass_good:
            self.move_to(self.pose_cmd.translated(0.08 * self._normal), speed_scale=0.6)
            self.enter("retreat")
            return
        self.attempts += 1
        self.log.recoveries += 1
        if self.attempts > self.config.max_retries:
            self.finish(gave_up=True)
            return
        self.pause()
        self._go_above_start("rewipe")

    def _retreat(self, sample: LoopSample, rig: SimRig) -> None:
        if self.motion_finished():
            self.finish()


def _idle(sample: LoopSample, rig: SimRig) -> None:
    """Terminal phases: hold still."""
