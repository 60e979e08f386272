"""Drawer Opening: slide friction, success at 15 cm, chest placement, state for the learner."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gelloforce.sim.tasks import TASKS, make_task, simulated_task_names
from gelloforce.sim.tasks.bare_scene import compile_task_scene
from gelloforce.sim.tasks.base import TaskNotBoundError
from gelloforce.sim.tasks.drawer_opening import DrawerOpening, DrawerOpeningConfig
from gelloforce.sim.tasks.real_tasks import RealDrawerOpening

TABLE_Z = 0.75


@pytest.fixture
def scene() -> tuple[DrawerOpening, mujoco.MjModel, mujoco.MjData]:
    task = DrawerOpening()
    model, data = compile_task_scene(task, TABLE_Z, seed=0)
    return task, model, data


def _push(task: DrawerOpening, model: mujoco.MjModel, data: mujoco.MjData, force_n: float) -> None:
    """Drive the slide with a constant force along its opening direction for 1 s."""
    for _ in range(int(round(1.0 / model.opt.timestep))):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[task.slide_dof] = force_n
        mujoco.mj_step(model, data)


def test_drawer_sticks_below_the_friction_force_and_slides_above_it(scene) -> None:
    task, model, data = scene
    friction = task.config.frictionloss_n
    _push(task, model, data, 0.8 * friction)
    assert task.opening_m(model, data) < 1e-3  # static: no creep
    task.reset(model, data, 0)
    _push(task, model, data, 1.5 * friction)
    assert task.opening_m(model, data) > 0.1
    task.reset(model, data, 0)
    _push(task, model, data, -2.0 * friction)  # pushing it further in: the closed stop
    assert task.opening_m(model, data) < 1e-3


def test_viscous_part_slows_a_moderate_pull(scene) -> None:
    """Just above the Coulomb force the damping caps the speed at (F - friction)/damping."""
    task, model, data = scene
    cfg = task.config
    _push(task, model, data, cfg.frictionloss_n + 2.0)
    speed = float(data.qvel[task.slide_dof])
    assert speed == pytest.approx(2.0 / cfg.damping_ns_per_m, rel=0.1)


def test_slide_range_is_longer_than_the_success_opening() -> None:
    cfg = DrawerOpeningConfig()
    assert cfg.success_opening_m == pytest.approx(0.15)
    assert cfg.slide_range_m[1] >= 0.25


def test_success_only_from_15_cm(scene) -> None:
    task, model, data = scene
    xy = task.sample_xy(3)
    task.place_chest(model, data, xy, opening_m=0.149)
    assert not task.success(model, data)
    assert task.metrics(model, data)["opening_m"] == pytest.approx(0.149)
    assert "14.9 cm" in task.describe_failure(model, data)
    task.place_chest(model, data, xy, opening_m=0.15)
    assert task.success(model, data)
    assert task.success(model, data, gripper_open=False)  # the gripper does not matter
    task.place_chest(model, data, xy, opening_m=0.0)
    assert "never moved" in task.describe_failure(model, data)


def test_placement_is_within_6_cm_and_deterministic_per_seed(scene) -> None:
    task, model, data = scene
    nominal = np.asarray(task.config.nominal_xy_m)
    draws = np.array([task.sample_xy(seed) for seed in range(200)])
    assert np.all(np.abs(draws - nominal) <= 0.06)
    assert np.ptp(draws, axis=0).min() > 0.08  # it does vary, over most of the range
    for seed in (0, 7, 1234):
        task.reset(model, data, seed)
        state = task.env_state(model, data)
        np.testing.assert_allclose(state[:2], task.sample_xy(seed))
        task.reset(model, data, seed + 1)
        task.reset(model, data, seed)
        np.testing.assert_array_equal(task.env_state(model, data), state)


def test_env_state_and_targets_follow_the_drawer(scene) -> None:
    task, model, data = scene
    task.place_chest(model, data, np.array([0.6, 0.02]), opening_m=0.0)
    closed = task.env_state(model, data)
    assert len(closed) == len(task.env_state_names)
    task.place_chest(model, data, np.array([0.6, 0.02]), opening_m=0.1)
    opened = task.env_state(model, data)
    names = task.env_state_names
    assert opened[names.index("opening_m")] == pytest.approx(0.1)
    # The handle comes out with the drawer, toward the robot (-x).
    assert opened[names.index("handle_x_m")] == pytest.approx(
        closed[names.index("handle_x_m")] - 0.1
    )
    t = task.targets(model, data)
    np.testing.assert_allclose(t["pull_dir"], [-1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(t["handle_pos"], opened[3:6])
    assert t["handle_pos"][2] == pytest.approx(TABLE_Z + task.config.geometry.handle_z_m)


def test_unbound_task_refuses_queries() -> None:
    task = DrawerOpening()
    with pytest.raises(TaskNotBoundError):
        _ = task.slide_dof
    with pytest.raises(TaskNotBoundError):
        _ = task.table_top_z


def test_registry_has_the_simulated_drawer_and_the_real_rule_is_kept() -> None:
    assert isinstance(make_task("drawer_opening"), DrawerOpening)
    assert "drawer_opening" in simulated_task_names()
    assert TASKS["drawer_opening"] is DrawerOpening
    real = RealDrawerOpening()
    assert real.name == DrawerOpening.name and not real.simulated
    assert real.score({"opening_cm": 15.0}) and not real.score({"opening_cm": 14.9})
