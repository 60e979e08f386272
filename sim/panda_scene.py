"""The simulated Panda workcell: arm + hand from the URDF on a table, cameras, actuators.

Built with MjSpec so task builders add their bodies through ``extras`` hooks, each a
callable that edits the spec before it is compiled. Conventions the hooks can rely on:
- world frame: z up, origin on the floor below the robot base; the robot base
  (``panda_link0``) sits on the table top at ``ROBOT_BASE_POS``, facing +x.
- ``TABLE_TOP_Z`` is the height of the table surface; the table spans
  x in [TABLE_X_RANGE], y in [-TABLE_HALF_WIDTH_M, TABLE_HALF_WIDTH_M].
- angles in the spec are radians (the URDF importer sets ``compiler.degree = False``).
- collisions: robot geoms use contype ``ROBOT_CONTYPE`` / conaffinity
  ``ROBOT_CONAFFINITY`` so the robot never collides with itself (the URDF's meshes
  overlap at ordinary poses) but collides with anything whose conaffinity has bit 0
  set, which MuJoCo's default (1/1) does.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np

# MuJoCo picks its OpenGL backend (MUJOCO_GL) when first imported: the programs choose
# it (the CLI's main, tests/conftest.py, the benchmarks), never an import of this module
# (sim/scene_frames.py says what to set when no context can be made).
# Under software GL (Mesa's llvmpipe behind EGL) rasterise in the calling thread, not in a
# pool of one thread per core: the simulation's frames are tiny (48x64 for policies and
# recordings), where the pool's hand-offs cost more than they save (2.2 against 3.7 ms
# per frame on the AMD EPYC of docs/benchmarks.md), and its threads would compete with
# the control tick and with a second rollout or training on the other core. Read when
# the first GL context is made; a value the user set wins.
os.environ.setdefault("LP_NUM_THREADS", "0")

import mujoco

from gelloforce.control.dynamics import DEFAULT_ARMATURE_KGM2
from gelloforce.control.follower.panda_constants import (
    ARM_JOINT_NAMES,
    FINGER_JOINT_NAMES,
    FINGER_OPEN_M,
    HOME_Q_RAD,
    TAU_MAX_NM,
)

SceneExtra = Callable[[mujoco.MjSpec], None]

PHYSICS_TIMESTEP_S = 0.001
"""1 kHz, the rate of Franka's control callback."""
TABLE_TOP_Z = 0.75
TABLE_HALF_THICKNESS_M = 0.025
TABLE_X_RANGE = (-0.3, 1.0)
TABLE_HALF_WIDTH_M = 0.7
ROBOT_BASE_POS = np.array([0.0, 0.0, TABLE_TOP_Z])
WORKSPACE_CENTER = np.array([0.5, 0.0, TABLE_TOP_Z])
"""A point on the table in front of the robot, where tasks put their objects."""

ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1

ARM_JOINT_DAMPING_NMS_RAD = 1.0
"""Viscous joint friction of the simulated arm (also in the estimator's friction model)."""
FINGER_ARMATURE_KG = 0.01
FINGER_DAMPING_NS_M = 5.0
GRIPPER_KP_N_M = 1000.0
GRIPPER_FORCE_MAX_N = 70.0
"""The Franka Hand's continuous grasping force."""

ARM_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
GRIPPER_ACTUATOR_NAME = "gripper"
HAND_BODY = "panda_hand"
TCP_BODY = "panda_hand_tcp"
WRIST_CAMERA = "wrist"
SCENE_CAMERA = "scene"
CAMERAS: tuple[str, ...] = (WRIST_CAMERA, SCENE_CAMERA)
#: The scene camera: above the robot's right shoulder, looking down across the workspace
#: where the tasks put their objects, narrow enough that they fill the frame. The first
#: camera (at x 1.6 m, facing the robot) saw the nut as 3 px and the door handle as 0 px
#: at the policy's 24x32 input (it looked at the back of the door); this one sees the
#: nut as ~24 px, the peg 6 px and the lever 3-7 px at 24x32 (tests/sim/test_cameras_see_tasks.py).
SCENE_CAMERA_POS = np.array([0.25, -0.35, TABLE_TOP_Z + 0.6])
SCENE_CAMERA_TARGET = np.array([0.58, 0.0, TABLE_TOP_Z + 0.03])
SCENE_CAMERA_FOVY_DEG = 40.0
MAX_RENDER_SIZE = (1280, 960)
"""Offscreen framebuffer (width, height): the largest image ``render`` can return."""


def look_at_quat(pos: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera at ``pos`` looking at ``target``.

    MuJoCo cameras look along their -z axis with +y up in the image.
    """
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=float)
    z_axis = np.asarray(pos, dtype=float) - np.asarray(target, dtype=float)
    z_axis /= np.linalg.norm(z_axis)
    x_axis = np.cross(up, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x_axis, y_axis, z_axis]).flatten())
    return quat


def add_fixed_block(
    spec: mujoco.MjSpec,
    pos: Sequence[float],
    size: Sequence[float],
    name: str = "block",
    rgba: Sequence[float] = (0.8, 0.3, 0.2, 1.0),
) -> mujoco.MjsBody:
    """Add an immovable box (half-sizes ``size``, centre ``pos`` in world) to the scene."""
    half = np.asarray(size, dtype=float)
    if half.shape != (3,) or np.any(half <= 0):
        raise ValueError(f"size must be three positive half-lengths, got {size}")
    body = spec.worldbody.add_body(name=name, pos=list(map(float, pos)))
    body.add_geom(
        name=f"{name}_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=half.tolist(),
        rgba=list(rgba),
    )
    return body


def _add_environment(spec: mujoco.MjSpec) -> None:
    world = spec.worldbody
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.1, 0.15, 0.2],
        width=256,
        height=256,
    )
    spec.add_material(name="floor", texrepeat=[8, 8], reflectance=0.1).textures[
        mujoco.mjtTextureRole.mjTEXROLE_RGB
    ] = "grid"
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4, 4, 0.1], material="floor"
    )
    x_lo, x_hi = TABLE_X_RANGE
    table = world.add_body(name="table", pos=[(x_lo + x_hi) / 2, 0.0, 0.0])
    half_x = (x_hi - x_lo) / 2
    table.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half_x, TABLE_HALF_WIDTH_M, TABLE_HALF_THICKNESS_M],
        pos=[0, 0, TABLE_TOP_Z - TABLE_HALF_THICKNESS_M],
        rgba=[0.55, 0.42, 0.3, 1],
    )
    leg_z = (TABLE_TOP_Z - 2 * TABLE_HALF_THICKNESS_M) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            table.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.03, 0.03, leg_z],
                pos=[sx * (half_x - 0.05), sy * (TABLE_HALF_WIDTH_M - 0.05), leg_z],
                rgba=[0.3, 0.3, 0.3, 1],
            )
    world.add_light(pos=[0.5, 0.0, 3.0], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    world.add_light(pos=[1.5, -1.5, 2.5], dir=[-1, 1, -1.5], diffuse=[0.3, 0.3, 0.3])
    world.add_camera(
        name=SCENE_CAMERA,
        pos=SCENE_CAMERA_POS.tolist(),
        quat=look_at_quat(SCENE_CAMERA_POS, SCENE_CAMERA_TARGET).tolist(),
        fovy=SCENE_CAMERA_FOVY_DEG,
    )


def _configure_robot(
    spec: mujoco.MjSpec, joint_armature_kgm2: float, joint_damping_nms_rad: float
) -> None:
    spec.body("panda_link0").pos = ROBOT_BASE_POS.tolist()
    for geom in spec.geoms:
        geom.contype = ROBOT_CONTYPE
        geom.conaffinity = ROBOT_CONAFFINITY
        geom.rgba = [0.92, 0.92, 0.95, 1.0]
    for name in FINGER_JOINT_NAMES:
        joint = spec.joint(name)
        joint.armature = FINGER_ARMATURE_KG
        joint.damping = [FINGER_DAMPING_NS_M, 0.0, 0.0]
    for body_name in ("panda_leftfinger", "panda_rightfinger"):
        for geom in spec.body(body_name).geoms:
            geom.condim = 4  # torsional friction so grasped objects do not spin
            geom.friction = [1.5, 0.01, 0.0001]
            geom.rgba = [0.2, 0.2, 0.2, 1.0]
    for joint_name, actuator_name, tau_max in zip(
        ARM_JOINT_NAMES, ARM_ACTUATOR_NAMES, TAU_MAX_NM, strict=True
    ):
        joint = spec.joint(joint_name)
        joint.armature = joint_armature_kgm2
        joint.damping = [joint_damping_nms_rad, 0.0, 0.0]  # linear term only
        spec.add_actuator(
            name=actuator_name,
            target=joint_name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrlrange=[-tau_max, tau_max],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
    gripper = spec.add_actuator(
        name=GRIPPER_ACTUATOR_NAME,
        target=FINGER_JOINT_NAMES[0],
        trntype=mujoco.mjtTrn.mjTRN_JOINT,
        ctrlrange=[0.0, FINGER_OPEN_M],
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        forcerange=[-GRIPPER_FORCE_MAX_N, GRIPPER_FORCE_MAX_N],
        forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    gripper.set_to_position(kp=GRIPPER_KP_N_M)
    # Wrist camera on the hand, beside the fingers, looking along the approach (+z).
    # Behind the fingers (the -x side of the hand), tilted 25 deg forward past them.
    tilt = np.zeros(4)
    mujoco.mju_axisAngle2Quat(tilt, np.array([0.0, 1.0, 0.0]), np.deg2rad(25.0))
    look_along_z = np.array([0.0, 1.0, 0.0, 0.0])  # camera -z onto hand +z
    wrist_quat = np.zeros(4)
    mujoco.mju_mulQuat(wrist_quat, tilt, look_along_z)
    spec.body(HAND_BODY).add_camera(
        name=WRIST_CAMERA, pos=[-0.06, 0.0, 0.075], quat=wrist_quat.tolist(), fovy=70
    )
    # Group 4 is hidden by default in renders; the site marks the grasp point for tasks.
    spec.body(TCP_BODY).add_site(name="tcp", size=[0.005, 0.005, 0.005], group=4)


def build_panda_spec(
    extras: Sequence[SceneExtra] = (),
    joint_armature_kgm2: float = DEFAULT_ARMATURE_KGM2,
    joint_damping_nms_rad: float = ARM_JOINT_DAMPING_NMS_RAD,
) -> mujoco.MjSpec:
    """The workcell spec; ``extras`` run last, in order, to add task bodies.

    No keyframe is defined (a keyframe must cover every qpos, including the free bodies
    tasks add); ``set_home`` or ``SimPandaFollower.reset`` put the arm at home.
    """
    from gelloforce.sim.scene_urdf import load_panda_urdf_spec

    spec = load_panda_urdf_spec()
    spec.modelname = "gelloforce_panda"
    spec.option.timestep = PHYSICS_TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth, spec.visual.global_.offheight = MAX_RENDER_SIZE
    spec.visual.quality.offsamples = OFFSCREEN_SAMPLES
    _configure_robot(spec, joint_armature_kgm2, joint_damping_nms_rad)
    _add_environment(spec)
    for extra in extras:
        extra(spec)
    return spec


#: Multisample anti-aliasing of the offscreen cameras (MuJoCo's ``offsamples``; its
#: default is 4). Off: under software GL a 48x64 frame takes 1.0 ms instead of 2.3 ms
#: (docs/benchmarks.md, AMD EPYC), and the policies see 24x32 images downsampled from it,
#: where the smoother edges of 4x sampling do not survive. 3.9 % of a 48x64 frame's
#: pixels differ by more than 8 levels between the two. Recordings store the value
#: (``render_offsamples``) and rollouts render with the value of the policy's training
#: data (:func:`learning.evaluate.evaluate`), so a policy never sees the other kind.
OFFSCREEN_SAMPLES = 0


def set_home(model: mujoco.MjModel, data: mujoco.MjData, q_rad: np.ndarray | None = None) -> None:
    """Put the arm at ``q_rad`` (default home) with the gripper open, at rest."""
    q = HOME_Q_RAD if q_rad is None else q_rad
    for name, value in zip(
        ARM_JOINT_NAMES + FINGER_JOINT_NAMES, [*q, FINGER_OPEN_M, FINGER_OPEN_M], strict=True
    ):
        joint = model.joint(name)
        data.qpos[joint.qposadr[0]] = value
        data.qvel[joint.dofadr[0]] = 0.0
    mujoco.mj_forward(model, data)


def build_panda_model(extras: Sequence[SceneExtra] = (), **kwargs: float) -> mujoco.MjModel:
    """Compile ``build_panda_spec(extras, **kwargs)``."""
    return build_panda_spec(extras, **kwargs).compile()
