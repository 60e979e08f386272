"""Simulated Panda follower: MuJoCo physics at 1 kHz, joint impedance, momentum observer.

Each physics step does what a Franka's 1 kHz callback does in libfranka's joint
impedance example: tau = K (q_d - q) - D dq + g(q), clipped to the torque limits, with
q_d moving toward the latest target at no more than the joint velocity limits. The
external torque is *estimated* by a momentum observer on a Pinocchio model carrying a
seeded model error, plus sensor noise and drifting bias, so free motion reads small but
non-zero torques as on a real arm; the exact contact torque is kept as ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypedDict

import mujoco
import numpy as np

from gelloforce.control.dynamics import DEFAULT_ARMATURE_KGM2, ModelError, PandaDynamics
from gelloforce.control.follower.base import FollowerState
from gelloforce.control.follower.estimate_noise import EstimateNoise, EstimateNoiseSource
from gelloforce.control.follower.panda_constants import (
    ARM_JOINT_NAMES,
    DAMPING_NMS_RAD,
    DOF,
    DQ_MAX_RAD_S,
    FINGER_JOINT_NAMES,
    FINGER_OPEN_M,
    HOME_Q_RAD,
    Q_MAX_RAD,
    Q_MIN_RAD,
    STIFFNESS_NM_RAD,
    TAU_MAX_NM,
    clip_to_joint_limits,
    validate_joint_vector,
)
from gelloforce.control.follower.target_speed import (
    CommandInterval,
    limit_speed,
    validate_speed_limits,
)
from gelloforce.control.momentum_observer import MomentumObserver, MomentumObserverConfig
from gelloforce.sim.panda_scene import (
    ARM_ACTUATOR_NAMES,
    ARM_JOINT_DAMPING_NMS_RAD,
    GRIPPER_ACTUATOR_NAME,
    SceneExtra,
    build_panda_spec,
    set_home,
)
from gelloforce.sim.scene_frames import SceneFrames, SceneSnapshot, check_camera, make_renderer

# Lookup table efc_type -> "is a contact row" (np.isin costs ~100 us per call here).
_IS_CONTACT_ROW = np.zeros(max(int(v) for v in mujoco.mjtConstraint.__members__.values()) + 1, bool)
for _contact_type in (
    mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS,
    mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL,
    mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC,
):
    _IS_CONTACT_ROW[int(_contact_type)] = True

_NEG_TAU_MAX_NM = -TAU_MAX_NM


def _joint_tuple(name: str, value: tuple[float, ...], positive: bool) -> np.ndarray:
    arr = validate_joint_vector(name, value)
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 for every joint, got {value}")
    if not positive and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 for every joint, got {value}")
    return arr


def _as_index(indices: list[int]) -> slice | np.ndarray:
    """A slice when the indices are contiguous (a view, and faster at 1 kHz)."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return np.array(indices)


@dataclass(frozen=True)
class SimFollowerConfig:
    """Settings of the simulated Panda."""

    stiffness_nm_rad: tuple[float, ...] = tuple(STIFFNESS_NM_RAD)
    damping_nms_rad: tuple[float, ...] = tuple(DAMPING_NMS_RAD)
    max_speed_rad_s: tuple[float, ...] = tuple(DQ_MAX_RAD_S)
    """Fastest the target may move per joint (rad/s, the Panda's velocity limits by
    default): a jump beyond it is clipped, as the safety net behind the control loop's
    own ramp, the same rule as the real adapters' (control/follower/target_speed.py)."""
    joint_limit_margin_rad: float = 0.01
    """Targets stay this far inside the Panda's position limits."""
    observer_gain_per_s: float = 50.0
    model_error: ModelError | None = field(default_factory=ModelError)
    """Inertial error of the estimator's model; None for a model identical to MuJoCo's."""
    noise: EstimateNoise = field(default_factory=EstimateNoise)
    home_q_rad: tuple[float, ...] = tuple(HOME_Q_RAD)
    joint_armature_kgm2: float = DEFAULT_ARMATURE_KGM2
    joint_damping_nms_rad: float = ARM_JOINT_DAMPING_NMS_RAD
    scene_extras: tuple[SceneExtra, ...] = ()
    """Hooks that add task bodies to the scene (see sim/panda_scene.py)."""

    def __post_init__(self) -> None:
        _joint_tuple("stiffness_nm_rad", self.stiffness_nm_rad, positive=True)
        _joint_tuple("damping_nms_rad", self.damping_nms_rad, positive=False)
        home = validate_joint_vector("home_q_rad", self.home_q_rad)
        if np.any(home < Q_MIN_RAD) or np.any(home > Q_MAX_RAD):
            raise ValueError(f"home_q_rad {home.tolist()} is outside the Panda joint limits")
        validate_speed_limits("max_speed_rad_s", self.max_speed_rad_s)
        for name in ("observer_gain_per_s", "joint_armature_kgm2"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in ("joint_limit_margin_rad", "joint_damping_nms_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if self.model_error is not None and not isinstance(self.model_error, ModelError):
            raise TypeError("model_error must be a ModelError or None")
        if not isinstance(self.noise, EstimateNoise):
            raise TypeError("noise must be an EstimateNoise")
        if not all(callable(extra) for extra in self.scene_extras):
            raise TypeError("scene_extras must be callables taking an MjSpec")

    @classmethod
    def exact(cls, **overrides: object) -> SimFollowerConfig:
        """An estimator with a perfect model and no noise (for testing the estimator)."""
        values: dict[str, object] = {"model_error": None, "noise": EstimateNoise.none()}
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]


class SimFollowerOptions(TypedDict, total=False):
    """:class:`SimFollowerConfig`'s fields but the scene's, as keyword settings (each
    optional): what ``sim.rig.SimRigConfig.follower`` may set."""

    stiffness_nm_rad: tuple[float, ...]
    damping_nms_rad: tuple[float, ...]
    max_speed_rad_s: tuple[float, ...]
    joint_limit_margin_rad: float
    observer_gain_per_s: float
    model_error: ModelError | None
    noise: EstimateNoise
    home_q_rad: tuple[float, ...]
    joint_armature_kgm2: float
    joint_damping_nms_rad: float


class SimPandaFollower:
    """The Follower protocol on a MuJoCo Panda; time advances only through ``advance``."""

    dof = DOF
    joint_limits_rad = (Q_MIN_RAD, Q_MAX_RAD)
    """The Panda's (:class:`~gelloforce.control.follower.base.StatesJointLimits`)."""

    def __init__(self, config: SimFollowerConfig | None = None) -> None:
        self.config = config or SimFollowerConfig()
        cfg = self.config
        self.spec = build_panda_spec(
            cfg.scene_extras,
            joint_armature_kgm2=cfg.joint_armature_kgm2,
            joint_damping_nms_rad=cfg.joint_damping_nms_rad,
        )
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm_qpos = _as_index([m.joint(n).qposadr[0] for n in ARM_JOINT_NAMES])
        self._arm_dof = _as_index([m.joint(n).dofadr[0] for n in ARM_JOINT_NAMES])
        self._finger_qpos = np.array([m.joint(n).qposadr[0] for n in FINGER_JOINT_NAMES])
        self._arm_act = _as_index([m.actuator(n).id for n in ARM_ACTUATOR_NAMES])
        self._gripper_act = m.actuator(GRIPPER_ACTUATOR_NAME).id
        self._h = float(m.opt.timestep)
        self._k = np.asarray(cfg.stiffness_nm_rad, dtype=float)
        self._d = np.asarray(cfg.damping_nms_rad, dtype=float)
        self._rate_rad_per_step = DQ_MAX_RAD_S * self._h
        self._friction_nms_rad = cfg.joint_damping_nms_rad

        self.nominal_dynamics = PandaDynamics(armature_kgm2=cfg.joint_armature_kgm2)
        self.estimator_dynamics = (
            self.nominal_dynamics
            if cfg.model_error is None
            else self.nominal_dynamics.perturbed(cfg.model_error)
        )
        self.observer = MomentumObserver(
            self.estimator_dynamics,
            MomentumObserverConfig(gain_per_s=cfg.observer_gain_per_s, dt_s=self._h),
        )
        self._noise = EstimateNoiseSource(cfg.noise, self._h)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._frames = SceneFrames(m, self.data)
        self._contact_force = np.zeros(0)
        self._qfrc_contact = np.zeros(m.nv)
        self.step_hooks: list[Callable[[mujoco.MjModel, mujoco.MjData], None]] = []
        """Called after every physics step with (model, data): task state that MuJoCo does
        not integrate (``SimTask.after_physics_step``, e.g. ink wiped off a board)."""
        self.velocity_limit_hits = 0
        """Physics steps in which some joint exceeded its velocity limit (braked)."""
        self._q_target: np.ndarray  # set by reset(), with the rest of the episode's state
        self._max_speed_rad_s = np.asarray(cfg.max_speed_rad_s, dtype=float)
        self._command_interval = CommandInterval(lambda: float(self.data.time))
        self.reset()

    # -- Follower protocol -----------------------------------------------------------
    def connect(self) -> None:
        """Nothing to reach: the simulation exists from construction."""

    def disconnect(self) -> None:
        """Release the offscreen renderers (their GL contexts)."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
        self._frames.close()

    def command(self, q_target_rad: np.ndarray, gripper: float) -> np.ndarray:
        """Set the impedance target; returns it after joint-limit and speed clipping."""
        q = validate_joint_vector("q_target_rad", q_target_rad)
        if not np.isfinite(gripper):
            raise ValueError(f"gripper must be finite, got {gripper}")
        q = clip_to_joint_limits(q, self.config.joint_limit_margin_rad)
        dt = self._command_interval.next()
        self._q_target = limit_speed(self._q_target, q, self._max_speed_rad_s, dt)
        self._gripper_cmd = min(max(float(gripper), 0.0), 1.0)
        return self._q_target.copy()

    def hold(self) -> None:
        """Freeze the target (and the interpolated set-point) at the measured position."""
        q = self.data.qpos[self._arm_qpos].copy()
        self._q_target = q
        self._q_desired = q.copy()
        self._command_interval.reset()

    def state(self) -> FollowerState:
        fingers = self.data.qpos[self._finger_qpos].tolist()
        finger_q = sum(fingers) / len(fingers)  # np.mean's result, without its ~5 us overhead
        return FollowerState(
            q_rad=self.data.qpos[self._arm_qpos].copy(),
            dq_rad_s=self.data.qvel[self._arm_dof].copy(),
            tau_ext_nm=self._tau_ext_nm.copy(),
            gripper=min(max(1.0 - float(finger_q) / FINGER_OPEN_M, 0.0), 1.0),
            tau_ext_true_nm=self._tau_ext_true_nm.copy(),
            time_s=float(self.data.time),
        )

    # -- simulation ------------------------------------------------------------------
    @property
    def q_target_rad(self) -> np.ndarray:
        return self._q_target.copy()

    @property
    def q_desired_rad(self) -> np.ndarray:
        """The set-point the impedance law tracks now (rate-limited toward the target)."""
        return self._q_desired.copy()

    def reset(self, q_rad: np.ndarray | None = None) -> None:
        """Back to ``q_rad`` (default: the configured home) at rest, gripper open.

        Resets the whole MjData (task objects return to their spec poses too) and the
        observer; the noise generator keeps running so episodes differ but repeat.
        """
        q = np.asarray(self.config.home_q_rad if q_rad is None else q_rad, dtype=float)
        q = validate_joint_vector("q_rad", q)
        if np.any(q < Q_MIN_RAD) or np.any(q > Q_MAX_RAD):
            raise ValueError(f"reset pose {q.tolist()} is outside the Panda joint limits")
        mujoco.mj_resetData(self.model, self.data)
        set_home(self.model, self.data, q)
        self._q_target = q.copy()
        self._q_desired = q.copy()
        self._command_interval.reset()
        self._gripper_cmd = 0.0
        self._time_debt_s = 0.0
        self._tau_ext_nm = np.zeros(DOF)
        self._tau_ext_true_nm = np.zeros(DOF)
        self.observer.reset()

    def reseed_noise(self, episode_seed: int) -> None:
        """The ``tau_ext`` estimate's noise from now on depends only on ``episode_seed``
        (:meth:`EstimateNoiseSource.reseed`)."""
        self._noise.reseed(episode_seed)

    def advance(self, dt_s: float) -> None:
        """Run the 1 kHz physics for ``dt_s`` (the control tick).

        Ticks that are not a multiple of 1 ms carry the remainder to the next call, so
        simulated time tracks the sum of ``dt_s`` exactly.
        """
        # math, not numpy, on these scalars: ~1 us less per call each, at 1 kHz.
        if not math.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        self._time_debt_s += dt_s
        n_steps = math.floor(self._time_debt_s / self._h + 1e-6)
        self._time_debt_s = max(self._time_debt_s - n_steps * self._h, 0.0)
        self.data.ctrl[self._gripper_act] = FINGER_OPEN_M * (1.0 - self._gripper_cmd)
        if n_steps == 0:
            return
        rate, neg_rate = self._rate_rad_per_step, -self._rate_rad_per_step
        for steps_left in range(n_steps, 0, -1):
            # Spread the target change over the tick, never faster than dq_max.
            step = (self._q_target - self._q_desired) / steps_left
            self._q_desired += np.minimum(np.maximum(step, neg_rate), rate)
            self._physics_step()
        # Only the state after the tick's last step can be read (``state``), so the
        # estimate's noise and the exact contact torque are computed for that step alone
        # (the noise source still advances through every step, so seeded runs repeat).
        estimate = self.observer.tau_ext_nm
        assert estimate is not None  # the observer has just been updated
        self._tau_ext_nm = estimate + self._noise.sample(n_steps)
        self._tau_ext_true_nm = self._contact_torque_on_arm()

    def _physics_step(self) -> None:
        """One 1 ms step: impedance law, momentum observer update, mj_step.

        The estimator's rigid-body terms are computed once and serve both the impedance
        law (its gravity compensation) and the observer.
        """
        d = self.data
        q = d.qpos[self._arm_qpos].copy()
        dq = d.qvel[self._arm_dof].copy()
        terms = self.observer.terms(q, dq)
        tau = self._k * (self._q_desired - q) - self._d * dq
        tau += terms.gravity
        over = np.abs(dq) - DQ_MAX_RAD_S
        if max(over.tolist()) > 0:  # a third of over.max()'s cost on 7 numbers
            # A real Panda would stop with a velocity-limit reflex; here: brake hard.
            self.velocity_limit_hits += 1
            tau -= np.where(over > 0, 4.0 * self._d * np.sign(dq) * over, 0.0)
        tau = np.minimum(np.maximum(tau, _NEG_TAU_MAX_NM), TAU_MAX_NM)  # np.clip is slower
        d.ctrl[self._arm_act] = tau
        tau -= self._friction_nms_rad * dq  # the observer's input: minus the friction model
        self.observer.integrate(q, dq, tau, terms)
        mujoco.mj_step(self.model, d)
        for hook in self.step_hooks:
            hook(self.model, d)

    def _contact_torque_on_arm(self) -> np.ndarray:
        """Exact contact torque of the last step, Franka sign: -(J_c^T f_c) on the arm.

        J_c^T f_c is the joint torque the contacts apply to the robot; the robot applies
        the opposite to the environment.
        """
        d = self.data
        if d.ncon == 0:
            return np.zeros(DOF)
        is_contact = _IS_CONTACT_ROW[d.efc_type]
        if self._contact_force.shape != (d.nefc,):
            self._contact_force = np.zeros(d.nefc)
        np.multiply(d.efc_force, is_contact, out=self._contact_force)
        mujoco.mj_mulJacTVec(self.model, d, self._qfrc_contact, self._contact_force)
        return -self._qfrc_contact[self._arm_dof]

    def render(self, camera: str, width: int, height: int) -> np.ndarray:
        """(height, width, 3) uint8 image from a named camera ("wrist", "scene", ...), of
        the live scene, on the physics' thread (a policy's inputs for this tick)."""
        check_camera(self.model, camera, width, height)
        renderer = self._renderers.get((width, height))
        if renderer is None:
            renderer = self._renderers[(width, height)] = make_renderer(self.model, width, height)
        renderer.update_scene(self.data, camera=camera)
        return renderer.render().copy()

    # -- frame source (control/frames.py): the recorder's images, made off the tick --------
    def frame_snapshot(self) -> SceneSnapshot:
        return self._frames.snapshot()

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        if not isinstance(snapshot, SceneSnapshot):
            raise TypeError(f"expected a SceneSnapshot, got {type(snapshot).__name__}")
        return self._frames.render(snapshot, camera, width, height)

    def release_render_thread(self) -> None:
        self._frames.release_thread()
