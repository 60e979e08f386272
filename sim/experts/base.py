"""The expert interface and the machinery shared by the scripted experts.

An expert plays the operator: each tick, after the loop has ticked, it looks at the
sample (leader, follower, forces) and at the scene, and says where the simulated hand
should pull GELLO (``ExpertAction``). It never touches the follower or MuJoCo state: the
only way it acts is ``rig.set_hand_target``, called by whoever runs it, so every
demonstration passes through the leader driver, the feedback loop and the follower
exactly as a person's would.

:class:`ScriptedExpert` plans in Cartesian space for the follower's TCP (timed line and
arc motions), turns the plan into joint targets with the DLS IK, and closes the loop on
the follower's measured joints (:mod:`gelloforce.sim.experts.tracking`). Subclasses are phase
machines: a dict from phase name to a handler, each handler deciding when to move on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypedDict

import numpy as np

from gelloforce.sim.experts.ik import DlsIk, IkConfig, IkResult
from gelloforce.sim.experts.tracking import JointTracker, TrackingConfig
from gelloforce.sim.experts.trajectory import ArcPath, JointMotion, LinePath, Motion, Pose

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.sim.rig import SimRig


#: The expert's own random stream, apart from the scene's. Tasks draw the scene from
#: ``default_rng(seed)``; an expert drawing from that same stream made its first draw
#: (whether to plant a missed grasp) the scene's first coordinate, so in
#: results/table1_cpu_v5 every planted miss fell where the object stood in the nearest
#: fifth of its x range, and a camera could tell which demonstrations would miss. DART
#: keeps its own stream the same way (``sim.dart``).
EXPERT_STREAM = 0xE1


@dataclass(frozen=True)
class ExpertAction:
    """What the simulated hand should do until the next tick."""

    q_hand_rad: np.ndarray
    """(7,) joint target the hand pulls GELLO toward (rad, follower joint coordinates)."""
    gripper: float
    """Trigger: 0 open .. 1 squeezed."""
    done: bool
    """The expert has finished (task done, or given up); the recorder may stop."""
    phase: str
    """Name of the current phase, e.g. ``grasp``, ``retry_grasp`` (logged per tick)."""


class Expert(Protocol):
    """A scripted operator for one task."""

    task_name: ClassVar[str]
    max_duration_s: float

    def reset(self, rig: SimRig, seed: int | None = None) -> None:
        """Plan a new episode from the task's targets; ``seed`` draws the variation."""

    def act(self, sample: LoopSample, rig: SimRig) -> ExpertAction:
        """The hand's target after this tick's ``LoopSample``."""


@dataclass(frozen=True)
class ExpertConfig:
    """Variation and limits shared by the scripted experts (units in names).

    By default the experts are **deterministic given the scene**: every plan parameter
    takes the middle of its range, there are no hesitations and no deliberate misses, so
    the only thing that differs between two episodes is what a camera can see (the
    objects' poses). Randomness a policy cannot observe is label noise to it: the first
    ACT runs learned nothing from datasets where 3/25 nut and 7/25 door episodes began
    with a deliberate miss and each had its own speed (``results/table1_small_cpu_v2``).
    ``vary=True`` (:meth:`human_like`) brings the operator-like variation back, for
    studying robustness or the force signal of recoveries.
    """

    vary: bool = False
    """Draw speed, plan offsets and pauses at random per episode (else: mid-range, none)."""

    speed_range_mps: tuple[float, float] = (0.12, 0.2)
    """TCP cruise speed, drawn once per episode: some operators are quicker."""
    angular_speed_rad_s: float = 0.8
    """Cruise rate for reorientation (scaled by the episode's speed factor)."""
    min_motion_s: float = 0.4
    pause_range_s: tuple[float, float] = (0.0, 0.35)
    """Hesitation before some phases, drawn each time."""
    converge_position_m: float = 0.004
    """How close the follower's TCP must come to the plan before a grasp closes."""
    converge_timeout_s: float = 2.0
    max_retries: int = 3
    """Failed grasps tried again before the expert gives up."""
    miss_probability: float = 0.0
    """Chance that an episode's first grasp is deliberately misplaced, as a person's
    sometimes is, so datasets contain recoveries (and the force signal that goes with
    them). Zero (the default) makes every first attempt a clean one."""
    max_duration_s: float = 40.0

    def __post_init__(self) -> None:
        low, high = self.speed_range_mps
        if not 0.0 < low <= high:
            raise ValueError(f"speed_range_mps must be 0 < low <= high, got {self.speed_range_mps}")
        p_low, p_high = self.pause_range_s
        if not 0.0 <= p_low <= p_high:
            raise ValueError(f"pause_range_s must be 0 <= low <= high, got {self.pause_range_s}")
        for name in ("angular_speed_rad_s", "min_motion_s", "converge_position_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.converge_timeout_s < 0.0 or self.max_retries < 0:
            raise ValueError("converge_timeout_s and max_retries must be >= 0")
        if not 0.0 <= self.miss_probability <= 1.0:
            raise ValueError(f"miss_probability must be in [0, 1], got {self.miss_probability}")
        if not self.max_duration_s > 0.0:
            raise ValueError(f"max_duration_s must be > 0, got {self.max_duration_s}")

    @classmethod
    def human_like(cls, **overrides: Any) -> ExpertConfig:
        """The first experts' operator-like variation: random speed, offsets, pauses and
        15 % deliberately missed first grasps (recoveries in the data)."""
        return cls(**{"vary": True, "miss_probability": 0.15, **overrides})


@dataclass
class ExpertLog:
    """What happened in the episode, for reports and the recorder's metadata."""

    phases: list[tuple[float, str]] = field(default_factory=list)
    """(time in s, phase entered)."""
    recoveries: int = 0
    """Retries after a failed grasp or a slip."""
    gave_up: bool = False
    planted_miss: bool = False
    """The first grasp was misplaced on purpose (``ExpertConfig.miss_probability``)."""


Handler = Callable[["LoopSample", "SimRig"], None]


class ExpertParts(TypedDict, total=False):
    """:class:`ScriptedExpert`'s settings besides ``config``, which a task's expert passes
    on as keywords."""

    ik_config: IkConfig | None
    tracking: TrackingConfig | None


class ScriptedExpert:
    """Phase machine over timed TCP motions, IK and the hand-target correction."""

    task_name: ClassVar[str]
    first_phase: ClassVar[str]

    def __init__(
        self,
        config: ExpertConfig | None = None,
        ik_config: IkConfig | None = None,
        tracking: TrackingConfig | None = None,
    ) -> None:
        self.config = config or ExpertConfig()
        self._ik_config = ik_config
        self._tracker = JointTracker(tracking)
        self.max_duration_s = self.config.max_duration_s
        self.handlers: dict[str, Handler] = {}
        self.phase = "idle"
        self.default_seed: int | None = None
        self.log = ExpertLog()
        self._rng = np.random.default_rng(0)

    # --- protocol ---------------------------------------------------------------------
    def reset(self, rig: SimRig, seed: int | None = None) -> None:
        """Plan a new episode; call after ``rig.reset(seed)``, before the first ``act``.

        ``seed`` (default: ``default_seed``, else ``rig.seed``) draws the episode's
        variation; the same seed on the same layout gives the same demonstration.
        """
        from gelloforce.sim.panda_scene import ROBOT_BASE_POS

        if seed is None:
            seed = self.default_seed if self.default_seed is not None else int(rig.seed)
        self._rng = np.random.default_rng([int(seed), EXPERT_STREAM])
        self._base_pos = np.asarray(ROBOT_BASE_POS, dtype=float)
        self._ik = DlsIk(rig.follower.nominal_dynamics, config=self._ik_config)
        self._tracker.reset()
        q0 = np.asarray(rig.follower.state().q_rad, dtype=float)
        self._q_plan = q0.copy()
        self._pose_cmd = self._world_pose(q0)
        self._motion: Motion | JointMotion | None = None
        self._t_s = float(rig.follower.data.time)
        self._t_last_s: float | None = None
        self._phase_t0_s = 0.0
        self._wait_until_s = 0.0
        self.gripper = 0.0
        self.hold_correction = False
        """Freeze the tracker's correction (pressing on a surface; see JointTracker)."""
        self.done = False
        self.log = ExpertLog()
        self.speed_factor = float(
            self.draw(*self.config.speed_range_mps) / max(self.config.speed_range_mps)
        )
        self.plan(rig)
        self.enter(self.first_phase)

    def act(self, sample: LoopSample, rig: SimRig) -> ExpertAction:
        # Simulated time from the physics, not sample.t_s: a loop ticked by hand (without
        # clock.wait()) keeps t_s at zero, while MuJoCo's clock always advances.
        t = float(rig.follower.data.time)
        dt = 0.0 if self._t_last_s is None else max(t - self._t_last_s, 0.0)
        self._t_last_s = t
        self._t_s = t
        if not self.done and t >= self._wait_until_s:
            self.handlers[self.phase](sample, rig)
        if isinstance(self._motion, JointMotion):
            self._q_plan = self._motion.q_at(t)
            self._pose_cmd = self._world_pose(self._q_plan)
        else:
            if self._motion is not None:
                self._pose_cmd = self._motion.pose_at(t)
            result = self._ik.solve(self._pose_cmd.as_matrix(self._base_pos), self._q_plan)
            self._q_plan = result.q_rad
        q_hand = self._tracker.update(
            self._q_plan, sample.q_follower, bool(sample.engaged), dt, self.hold_correction
        )
        return ExpertAction(
            q_hand_rad=q_hand, gripper=float(self.gripper), done=self.done, phase=self.phase
        )

    # --- for subclasses ---------------------------------------------------------------
    def plan(self, rig: SimRig) -> None:
        """Draw the episode's variation and register the phase handlers."""
        raise NotImplementedError

    def enter(self, phase: str, t_s: float | None = None) -> None:
        if phase not in self.handlers:
            raise KeyError(f"{type(self).__name__}: no handler for phase {phase!r}")
        self.phase = phase
        self._phase_t0_s = self._t_s if t_s is None else t_s
        self.log.phases.append((self._phase_t0_s, phase))

    def finish(self, gave_up: bool = False) -> None:
        self.done = True
        self.log.gave_up = gave_up
        self.enter("done" if not gave_up else "gave_up")

    @property
    def phase_time_s(self) -> float:
        """Seconds since the current phase began."""
        return self._t_s - self._phase_t0_s

    def draw(self, low: float, high: float, size: int | None = None) -> float | np.ndarray:
        """A plan parameter in [low, high]: random with ``config.vary``, else the middle."""
        if self.config.vary:
            return self._rng.uniform(low, high, size)
        mid = 0.5 * (low + high)
        return mid if size is None else np.full(size, mid)

    def pause(self, low_s: float | None = None, high_s: float | None = None) -> None:
        """Hesitate: handlers are not called for a random short while (with
        ``config.vary``; a deterministic expert waits only the shortest time, ``low_s``,
        because a policy cannot tell from its inputs when a pause of random length ends)."""
        lo = self.config.pause_range_s[0] if low_s is None else low_s
        hi = self.config.pause_range_s[1] if high_s is None else high_s
        wait = float(self._rng.uniform(lo, hi)) if self.config.vary else lo
        self._wait_until_s = self._t_s + wait

    def move_to(
        self, target: Pose, speed_scale: float = 1.0, duration_s: float | None = None
    ) -> None:
        """Start a straight motion from the commanded pose, timed by distance and speed,
        or over ``duration_s`` where the task sets the pace (a pull against friction)."""
        if duration_s is not None:
            duration_s = max(duration_s, self.config.min_motion_s)
            self._motion = Motion(LinePath(self._pose_cmd, target), self._t_s, duration_s)
            return
        dist_m, angle_rad = self._pose_cmd.distance_to(target)
        speed = max(self.config.speed_range_mps) * self.speed_factor * speed_scale
        duration = max(
            dist_m / speed,
            angle_rad / (self.config.angular_speed_rad_s * self.speed_factor * speed_scale),
            self.config.min_motion_s,
        )
        self._motion = Motion(LinePath(self._pose_cmd, target), self._t_s, duration)

    def move_arc(
        self, axis: np.ndarray, point: np.ndarray, angle_rad: float, duration_s: float
    ) -> None:
        """Carry the commanded pose about an axis (a lever's spindle, a door's hinge)."""
        path = ArcPath(self._pose_cmd, np.asarray(axis), np.asarray(point), angle_rad)
        self._motion = Motion(path, self._t_s, max(duration_s, self.config.min_motion_s))

    def move_joints(self, q_goal_rad: np.ndarray, speed_rad_s: float = 0.6) -> None:
        """Joint-space move from the planned joints, timed by the largest joint change."""
        q_goal = np.asarray(q_goal_rad, dtype=float)
        biggest = float(np.max(np.abs(q_goal - self._q_plan)))
        duration = max(biggest / (speed_rad_s * self.speed_factor), self.config.min_motion_s)
        self._motion = JointMotion(self._q_plan.copy(), q_goal, self._t_s, duration)

    def set_rest_posture(self, q_rad: np.ndarray) -> None:
        """Posture the IK's nullspace pulls toward (keeps the solver on one branch)."""
        self._ik.q_rest_rad = np.asarray(q_rad, dtype=float).copy()

    def solve_ik(self, pose: Pose, q_seed_rad: np.ndarray, rounds: int = 1) -> IkResult:
        """IK of a world-frame pose; ``rounds`` > 1 walks further from a distant seed."""
        q = np.asarray(q_seed_rad, dtype=float)
        result = self._ik.solve(pose.as_matrix(self._base_pos), q)
        for _ in range(max(1, rounds) - 1):
            result = self._ik.solve(pose.as_matrix(self._base_pos), result.q_rad)
        return result

    def motion_finished(self) -> bool:
        return self._motion is None or self._motion.finished(self._t_s)

    @property
    def pose_cmd(self) -> Pose:
        """The TCP pose the plan asks for now (world frame)."""
        return self._pose_cmd

    def tcp_pose(self, sample: LoopSample) -> Pose:
        """The follower's measured TCP pose (world frame), from its joint angles."""
        return self._world_pose(np.asarray(sample.q_follower, dtype=float))

    def tracking_error_m(self, sample: LoopSample) -> float:
        return float(np.linalg.norm(self.tcp_pose(sample).pos - self._pose_cmd.pos))

    def settled(self, sample: LoopSample) -> bool:
        """The motion is over and the follower has arrived (or waiting longer is futile)."""
        if not self.motion_finished():
            return False
        arrived = self.tracking_error_m(sample) <= self.config.converge_position_m
        slow = float(np.max(np.abs(sample.dq_follower))) < 0.05
        end = self._motion.t0_s + self._motion.duration_s if self._motion else self._t_s
        timed_out = self._t_s - end > self.config.converge_timeout_s
        return (arrived and slow) or timed_out

    def _world_pose(self, q_rad: np.ndarray) -> Pose:
        T = self._ik.pose(q_rad)
        return Pose(T[:3, 3] + self._base_pos, T[:3, :3].copy())
