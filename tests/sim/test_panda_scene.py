"""The MuJoCo workcell: compiles, renders offscreen, agrees with the Pinocchio model."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported

import mujoco
import numpy as np
import pytest

from gelloforce.control.dynamics import PandaDynamics
from gelloforce.control.follower.panda_constants import (
    ARM_JOINT_NAMES,
    HOME_Q_RAD,
    Q_MAX_RAD,
    Q_MIN_RAD,
)
from gelloforce.sim.panda_scene import (
    CAMERAS,
    ROBOT_BASE_POS,
    ROBOT_CONTYPE,
    TABLE_TOP_Z,
    add_fixed_block,
    build_panda_model,
    build_panda_spec,
    set_home,
)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_panda_model()


def test_physics_settings(model):
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nu == 8  # seven torque motors + the gripper
    for name in ARM_JOINT_NAMES:
        joint = model.joint(name)
        assert model.dof_armature[joint.dofadr[0]] == pytest.approx(0.1)
        assert model.dof_damping[joint.dofadr[0]] > 0
    assert {model.camera(i).name for i in range(model.ncam)} >= set(CAMERAS)


def test_robot_base_sits_on_the_table(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.body("panda_link0").xpos, ROBOT_BASE_POS)
    table_top = data.geom("table_top")
    assert table_top.xpos[2] + model.geom("table_top").size[2] == pytest.approx(TABLE_TOP_Z)


def test_no_robot_self_contacts_at_random_poses(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    robot_geoms = {i for i in range(model.ngeom) if model.geom_contype[i] == ROBOT_CONTYPE}
    for _ in range(50):
        set_home(model, data, Q_MIN_RAD + rng.uniform(0.1, 0.9, 7) * (Q_MAX_RAD - Q_MIN_RAD))
        pairs = {(c.geom1, c.geom2) for c in data.contact[: data.ncon]}
        assert not [p for p in pairs if p[0] in robot_geoms and p[1] in robot_geoms]


def test_mujoco_and_pinocchio_agree_on_kinematics_and_inertia(model):
    data = mujoco.MjData(model)
    dynamics = PandaDynamics()
    rng = np.random.default_rng(1)
    full_m = np.zeros((model.nv, model.nv))
    for _ in range(5):
        q = Q_MIN_RAD + rng.uniform(0.1, 0.9, 7) * (Q_MAX_RAD - Q_MIN_RAD)
        set_home(model, data, q)
        t_base_tcp = dynamics.forward_kinematics(q, frame="panda_hand_tcp")
        np.testing.assert_allclose(
            data.body("panda_hand_tcp").xpos, ROBOT_BASE_POS + t_base_tcp[:3, 3], atol=1e-9
        )
        np.testing.assert_allclose(
            data.body("panda_hand_tcp").xmat.reshape(3, 3), t_base_tcp[:3, :3], atol=1e-9
        )
        mujoco.mj_fullM(model, data, full_m)
        # Fingers open in both models; their coupling to the arm is not in the 7x7 block.
        np.testing.assert_allclose(full_m[:7, :7], dynamics.mass_matrix(q), atol=1e-9)
        np.testing.assert_allclose(data.qfrc_bias[:7], dynamics.gravity(q), atol=1e-9)


def test_extras_hooks_add_bodies_in_order():
    calls = []

    def first(spec):
        calls.append("first")
        add_fixed_block(spec, [0.5, 0.0, TABLE_TOP_Z + 0.05], [0.05, 0.05, 0.05], name="b1")

    def second(spec):
        calls.append("second")
        assert spec.body("b1") is not None

    model = build_panda_spec([first, second]).compile()
    assert calls == ["first", "second"]
    assert model.geom("b1_geom").size.tolist() == pytest.approx([0.05, 0.05, 0.05])


@pytest.mark.parametrize("size", [[0.1, 0.1], [0.1, -0.1, 0.1]])
def test_add_fixed_block_rejects_bad_sizes(size):
    with pytest.raises(ValueError, match="half-lengths"):
        add_fixed_block(build_panda_spec(), [0, 0, 1], size)


def test_both_cameras_render_offscreen(model):
    data = mujoco.MjData(model)
    set_home(model, data, HOME_Q_RAD)
    with mujoco.Renderer(model, height=48, width=64) as renderer:
        images = {}
        for camera in CAMERAS:
            renderer.update_scene(data, camera=camera)
            images[camera] = renderer.render().copy()
    for image in images.values():
        assert image.shape == (48, 64, 3) and image.dtype == np.uint8
        assert image.std() > 5  # a real picture, not a blank buffer
    assert not np.array_equal(images["wrist"], images["scene"])
