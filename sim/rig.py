"""The simulated rig: a virtual GELLO on the real driver, a MuJoCo Panda, and a task.

Nothing here takes a shortcut around the real code path: the leader is
:class:`control.leader.GelloLeader` on :class:`control.dynamixel.bus.DynamixelBus` on the
unmodified SDK ``PacketHandler``, talking Protocol 2.0 to the emulated servos through the
in-process port; it is calibrated at start-up with the same procedure a person runs on a
real GELLO (arm held in the home pose, quarter-turn offsets searched). Only the operator
is simulated: a spring-damper hand whose target a script, a browser drag handle or a
test sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from gelloforce.control.calibration import PANDA_HOME_RAD, GelloCalibration, solve_offsets
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.constants import GELLO_BAUD_BPS
from gelloforce.control.leader import GelloLeader, LeaderConfig
from gelloforce.control.rig import GELLO_LENGTH_SCALE
from gelloforce.sim.operator_hand import OperatorHandConfig

if TYPE_CHECKING:
    from gelloforce.control.rig import Advanceable
    from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
    from gelloforce.sim.panda_scene import SceneExtra
    from gelloforce.sim.sim_follower import SimFollowerOptions, SimPandaFollower
    from gelloforce.sim.transports import InProcessPort
    from gelloforce.sim.virtual_gello import VirtualGello

#: Quarter-turn horn offsets and servo directions planted in the virtual GELLO, so that
#: the start-up calibration has real work to do (a real GELLO is never at zero either).
PLANTED_OFFSETS_RAD = tuple(k * math.pi / 2 for k in (0, 1, -1, 2, 0, -1, 1)) + (0.0,)
PLANTED_SIGNS = (1, -1, 1, 1, -1, 1, 1, 1)


def default_hand() -> OperatorHandConfig:
    """A person holding GELLO firmly: 5 Nm/rad and 0.2 Nm s/rad on the big joints.

    The damping is lower on the light distal joints and the trigger: the emulator applies
    it explicitly at a 1 ms step, which is stable only while damping * dt / inertia < 2
    (trigger: 5e-5 kg m², so at most 0.1 Nm s/rad; 0.02 leaves a wide margin).
    """
    return OperatorHandConfig(
        stiffness_nm_per_rad=5.0,
        damping_nms_per_rad=(0.2, 0.2, 0.2, 0.2, 0.1, 0.1, 0.05, 0.02),
    )


def _no_options() -> SimFollowerOptions:
    return {}


@dataclass
class SimRigConfig:
    """What to simulate."""

    task: str | None = "nut_assembly"
    seed: int = 0
    #: Emulated bus speed; the in-process port has no wire, this only sets the register.
    baud_rate_bps: int = GELLO_BAUD_BPS
    follower: SimFollowerOptions = field(default_factory=_no_options)
    #: Extra scene builders (``spec -> None``), e.g. a fixed block for contact tests.
    scene_extras: tuple[SceneExtra, ...] = ()
    #: The simulated operator's hand (sim.operator_hand.OperatorHandConfig). The default
    #: is a person holding GELLO firmly (co-contracted arm): 5 Nm/rad, 0.2 Nm s/rad.
    hand: OperatorHandConfig | None = None
    #: Issue 17: the virtual GELLO's rigid-body arm (sim.leader_dynamics.LeaderDynamicsConfig):
    #: gravity, link masses, stiction. None (default): the gravity-free decoupled axes.
    leader_dynamics: LeaderDynamicsConfig | None = None


class _GelloClock:
    """Adapts :meth:`VirtualGello.step` to the loop's ``advance(dt_s)``."""

    def __init__(self, gello: VirtualGello) -> None:
        self.gello = gello

    def advance(self, dt_s: float) -> None:
        self.gello.step(dt_s)


@dataclass
class SimRig:
    """Everything the loop, the recorder and the experts need, in one place."""

    gello: VirtualGello
    port: InProcessPort
    bus: DynamixelBus
    leader: GelloLeader
    follower: SimPandaFollower
    task: Any
    calibration: GelloCalibration
    seed: int
    length_scale: float = GELLO_LENGTH_SCALE

    @property
    def simulated(self) -> list[Advanceable]:
        return [_GelloClock(self.gello), self.follower]

    def follower_jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.follower.nominal_dynamics.jacobian(q)

    def leader_jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.follower.nominal_dynamics.jacobian(q, length_scale=self.length_scale)

    def set_hand_target(self, q_rad: np.ndarray, gripper: float) -> None:
        self.gello.hand.set_target(np.asarray(q_rad, dtype=float), float(gripper))

    def hand_target(self) -> np.ndarray:
        return np.asarray(self.gello.hand.target_q_rad, dtype=float)

    def scene_qpos(self) -> np.ndarray:
        return np.asarray(self.follower.data.qpos)

    def task_success(self) -> bool | None:
        if self.task is None:
            return None
        return bool(self.task.success(self.follower.model, self.follower.data))

    def reset(self, seed: int | None = None) -> int:
        """New episode: robot and GELLO to home, task objects re-randomised in place.

        Given a ``seed``, the episode is a function of it alone: the task's scene and the
        ``tau_ext`` noise are drawn from it (a rollout on seed s is the same on any rig,
        after anything). Without one, the scene repeats and the noise runs on."""
        if seed is not None:
            self.seed = int(seed)
        self.follower.reset()
        if seed is not None:
            self.follower.reseed_noise(self.seed)
        # The person puts GELLO back in the home pose: set the emulated arm's state.
        physics = self.gello.physics
        physics.q_rad[:7] = PANDA_HOME_RAD
        physics.q_rad[7] = self.gello.config.hand.gripper_open_rad
        physics.dq_rad_s[:] = 0.0
        self.gello.hand.set_target(np.asarray(PANDA_HOME_RAD), 0.0)
        if self.task is not None:
            self.task.reset(self.follower.model, self.follower.data, self.seed)
        return self.seed

    def render(self, camera: str, width: int, height: int) -> np.ndarray:
        return self.follower.render(camera, width, height)

    def frame_snapshot(self) -> object:
        return self.follower.frame_snapshot()

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        return self.follower.render_snapshot(snapshot, camera, width, height)

    def release_render_thread(self) -> None:
        self.follower.release_render_thread()

    def close(self) -> None:
        self.leader.disconnect()


def build_sim_rig(config: SimRigConfig | None = None) -> SimRig:
    """Build the rig, connect the leader through the SDK and calibrate it as a user would."""
    from gelloforce.sim.panda_scene import TABLE_TOP_Z
    from gelloforce.sim.sim_follower import SimFollowerConfig, SimPandaFollower
    from gelloforce.sim.tasks import make_task
    from gelloforce.sim.tasks.base import SimTask
    from gelloforce.sim.transports import InProcessPort
    from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

    config = config or SimRigConfig()
    task = make_task(config.task) if config.task else None
    if task is not None and not isinstance(task, SimTask):
        raise ValueError(f"task {config.task!r} is a real-robot task; it has no simulation")
    extras = tuple(config.scene_extras)
    if task is not None:
        extras += (lambda spec: task.build(spec, TABLE_TOP_Z),)
    follower = SimPandaFollower(SimFollowerConfig(scene_extras=extras, **config.follower))
    if task is not None:
        task.bind(follower.model, follower.data)
        if task.steps_with_physics:  # e.g. ink wiped off a board at every physics step
            follower.step_hooks.append(task.after_physics_step)

    gello = VirtualGello(
        VirtualGelloConfig(
            baud_rate_bps=config.baud_rate_bps,
            joint_offsets_rad=PLANTED_OFFSETS_RAD,
            joint_signs=PLANTED_SIGNS,
            initial_q_rad=(*PANDA_HOME_RAD, 0.0),
            seed=config.seed,
            hand=config.hand or default_hand(),
            rigid_body=config.leader_dynamics,
        )
    )
    port = InProcessPort(gello)
    port.openPort()
    port.setBaudRate(config.baud_rate_bps)
    bus = DynamixelBus(port)
    signs = PLANTED_SIGNS[:7]  # the GELLO build's known servo directions
    provisional = GelloCalibration(joint_signs=signs)
    leader = GelloLeader(bus, provisional, LeaderConfig())
    leader.connect()
    theta, _, _ = leader.read_servo_angles()
    result = solve_offsets(theta[:7], signs, PANDA_HOME_RAD)
    calibration = GelloCalibration(
        joint_signs=signs,
        joint_offsets_rad=result.offsets_rad,
        gripper_open_rad=float(theta[7]),
        gripper_closed_rad=float(theta[7])
        + (gello.config.hand.gripper_closed_rad - gello.config.hand.gripper_open_rad),
        notes="virtual GELLO, calibrated at start-up in the home pose",
    )
    leader.calibration = calibration
    rig = SimRig(
        gello=gello,
        port=port,
        bus=bus,
        leader=leader,
        follower=follower,
        task=task,
        calibration=calibration,
        seed=config.seed,
    )
    rig.reset(config.seed)
    return rig
