"""Nut Assembly: geometry, success on hand-placed states, physics of the drop, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gelloforce.sim.tasks.bare_scene import bare_table_spec, compile_task_scene
from gelloforce.sim.tasks.base import TaskNotBoundError
from gelloforce.sim.tasks.nut_assembly import NutAssembly, NutAssemblyConfig, NutGeometry

TABLE_Z = 0.75


@pytest.fixture
def scene() -> tuple[NutAssembly, mujoco.MjModel, mujoco.MjData]:
    task = NutAssembly()
    model, data = compile_task_scene(task, TABLE_Z, seed=0)
    return task, model, data


def _step(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
    for _ in range(n):
        mujoco.mj_step(model, data)


def _peg_xy(task: NutAssembly) -> np.ndarray:
    return np.array(task.config.peg_xy_m)


def test_hole_is_clearly_larger_than_peg_and_handle_fits_gripper() -> None:
    geo = NutGeometry()
    assert geo.hole_radius_m == pytest.approx(0.034)
    assert geo.hole_clearance_m >= 0.01
    assert 2 * geo.handle_half_width_m < 0.06


def test_nut_is_light_and_graspable(scene) -> None:
    task, model, _ = scene
    nut = model.body("nut_assembly/nut").id
    assert 0.03 < model.body_subtreemass[nut] < 0.3
    handle = model.geom("nut_assembly/handle")
    assert handle.condim[0] in (4, 6)
    assert handle.friction[0] == pytest.approx(1.0)


def test_all_names_are_prefixed(scene) -> None:
    _, model, _ = scene
    named = (
        [model.body(i).name for i in range(1, model.nbody)]
        + [model.site(i).name for i in range(model.nsite)]
        + [model.joint(i).name for i in range(model.njnt)]
    )
    assert named and all(n.startswith("nut_assembly/") for n in named)


def test_nut_centred_on_peg_is_success(scene) -> None:
    task, model, data = scene
    peg = _peg_xy(task)
    task.place_nut(model, data, np.array([*peg, TABLE_Z + 0.01]), yaw_rad=0.3)
    assert task.success(model, data)
    assert task.success(model, data, gripper_open=True)
    metrics = task.metrics(model, data)
    assert metrics["on_peg"] == 1.0
    assert metrics["peg_top_above_ring_m"] == pytest.approx(0.08, abs=1e-6)


def test_nut_on_peg_but_gripper_closed_is_not_success(scene) -> None:
    task, model, data = scene
    task.place_nut(model, data, np.array([*_peg_xy(task), TABLE_Z + 0.01]), yaw_rad=0.0)
    assert not task.success(model, data, gripper_open=False)


def test_nut_beside_peg_is_not_success(scene) -> None:
    task, model, data = scene
    beside = _peg_xy(task) + np.array([0.0, -0.12])
    task.place_nut(model, data, np.array([*beside, TABLE_Z + 0.01]), yaw_rad=0.0)
    assert not task.success(model, data)
    assert task.metrics(model, data)["nut_peg_xy_dist_m"] == pytest.approx(0.12)


def test_nut_above_peg_top_is_not_success(scene) -> None:
    task, model, data = scene
    task.place_nut(model, data, np.array([*_peg_xy(task), TABLE_Z + 0.10]), yaw_rad=0.0)
    assert not task.success(model, data)
    assert task.metrics(model, data)["peg_top_above_ring_m"] < 0


def test_nut_touched_by_moving_body_is_not_released() -> None:
    """A free block leaning on the handle stands in for a finger that still holds it."""
    task = NutAssembly()
    spec = bare_table_spec(TABLE_Z)
    task.build(spec, TABLE_Z)
    probe = spec.worldbody.add_body(name="probe", pos=[0.0, 0.0, 2.0])
    probe.add_freejoint()
    probe.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.01, 0.01])
    model = spec.compile()
    data = mujoco.MjData(model)
    task.bind(model, data)
    peg = _peg_xy(task)
    task.place_nut(model, data, np.array([*peg, TABLE_Z + 0.01]), yaw_rad=0.0)
    assert task.success(model, data)
    handle = task.targets(model, data)["handle_pos"]
    probe_q = model.joint(model.body("probe").jntadr[0]).qposadr[0]
    # Resting on the handle's top face, slightly pressed in.
    data.qpos[probe_q : probe_q + 3] = handle + np.array([0.0, 0.0, 0.015 + 0.0099])
    mujoco.mj_forward(model, data)
    assert task.metrics(model, data)["nut_touched"] == 1.0
    assert not task.success(model, data)


def test_released_nut_slides_down_the_peg() -> None:
    """Dropped 5 mm off-centre above the peg, the nut falls to the table around it."""
    task = NutAssembly()
    model, data = compile_task_scene(task, TABLE_Z, seed=0)
    peg_top = task.targets(model, data)["peg_top"]
    start = np.array([peg_top[0] + 0.005, peg_top[1] - 0.003, peg_top[2] + 0.03])
    task.place_nut(model, data, start, yaw_rad=1.0)
    assert not task.success(model, data)
    _step(model, data, 800)
    assert task.success(model, data)
    assert task.metrics(model, data)["nut_height_above_table_m"] == pytest.approx(0.0, abs=1e-3)


def test_nut_dropped_off_centre_lands_on_peg_top_and_fails() -> None:
    task = NutAssembly()
    model, data = compile_task_scene(task, TABLE_Z, seed=0)
    peg_top = task.targets(model, data)["peg_top"]
    # 3 cm off: the ring's segment lands on the peg's top face.
    task.place_nut(model, data, peg_top + np.array([0.03, 0.0, 0.02]), yaw_rad=math.pi / 8)
    _step(model, data, 300)
    assert not task.success(model, data)


def test_targets_are_consistent_world_frame(scene) -> None:
    task, model, data = scene
    t = task.targets(model, data)
    assert np.linalg.norm(t["handle_axis"]) == pytest.approx(1.0)
    assert float(t["handle_axis"] @ t["grasp_closing_axis"]) == pytest.approx(0.0, abs=1e-12)
    expected_offset = task.config.geometry.handle_offset_m
    assert np.linalg.norm(t["handle_offset"]) == pytest.approx(np.linalg.norm(expected_offset))
    assert t["peg_top"][2] == pytest.approx(TABLE_Z + 0.10)
    # Moving the nut so that the handle sits at place_handle_pos seats it on the peg.
    yaw = float(t["nut_yaw_rad"])
    seat = t["place_handle_pos"] - t["handle_offset"]
    task.place_nut(model, data, seat, yaw)
    assert task.success(model, data)


def test_reset_draws_pose_from_seed_in_range(scene) -> None:
    task, model, data = scene
    cfg = task.config
    xy, yaw = task.sample_pose(11)
    task.reset(model, data, 11)
    t = task.targets(model, data)
    np.testing.assert_allclose(t["nut_pos"][:2], xy)
    assert t["nut_pos"][2] == pytest.approx(TABLE_Z + 0.01)
    assert cfg.nut_x_range_m[0] <= xy[0] <= cfg.nut_x_range_m[1]
    assert cfg.nut_y_range_m[0] <= xy[1] <= cfg.nut_y_range_m[1]
    assert abs(yaw - cfg.nominal_yaw_rad) <= cfg.yaw_half_range_rad


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**31))
def test_reset_never_overlaps_peg(seed: int) -> None:
    task = NutAssembly()
    model, data = compile_task_scene(task, TABLE_Z, seed=seed)
    nut_geoms = {
        g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("nut_assembly/nut").id
    }
    peg_geom = model.geom("nut_assembly/peg_geom").id
    for g1, g2 in data.contact.geom[: data.ncon]:
        assert not ({int(g1), int(g2)} & nut_geoms and peg_geom in (g1, g2))


def _episode(task: NutAssembly, model, data, seed: int) -> np.ndarray:
    """Reset to ``seed`` and push the nut across the table; return the final state."""
    mujoco.mj_resetData(model, data)
    task.reset(model, data, seed)
    nut = model.body("nut_assembly/nut").id
    for _ in range(300):
        data.xfrc_applied[nut, :3] = [0.3, 0.2, 0.0]
        mujoco.mj_step(model, data)
    return np.concatenate([data.qpos, data.qvel])


def test_same_seed_same_episode_and_reset_without_rebuilding(scene) -> None:
    task, model, data = scene
    first = _episode(task, model, data, seed=5)
    other = _episode(task, model, data, seed=6)
    again = _episode(task, model, data, seed=5)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    # A second, independently built scene gives the same episode for the same seed.
    task2 = NutAssembly()
    model2, data2 = compile_task_scene(task2, TABLE_Z, seed=0)
    np.testing.assert_array_equal(first, _episode(task2, model2, data2, seed=5))


def test_reset_puts_nut_at_rest(scene) -> None:
    task, model, data = scene
    _episode(task, model, data, seed=2)
    task.reset(model, data, 3)
    dof = model.jnt_dofadr[model.joint("nut_assembly/nut_free").id]
    np.testing.assert_array_equal(data.qvel[dof : dof + 6], 0.0)
    _step(model, data, 200)
    assert np.abs(data.qvel[dof : dof + 6]).max() < 1e-3


def test_unbound_task_refuses_queries() -> None:
    task = NutAssembly()
    spec = bare_table_spec(TABLE_Z)
    task.build(spec, TABLE_Z)
    model = spec.compile()
    data = mujoco.MjData(model)
    with pytest.raises(TaskNotBoundError, match="bind"):
        task.success(model, data)
    task.bind(model, data)
    other = spec.compile()
    with pytest.raises(TaskNotBoundError, match="another model"):
        task.reset(other, mujoco.MjData(other), 0)


def test_bind_without_build_names_the_missing_part() -> None:
    model = bare_table_spec(TABLE_Z).compile()
    with pytest.raises(TaskNotBoundError, match="nut_assembly/nut"):
        NutAssembly().bind(model, mujoco.MjData(model))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"nut_x_range_m": (0.6, 0.5)}, "low <= high"),
        ({"peg_xy_m": (0.56, -0.05)}, "overlap"),
        ({"yaw_half_range_rad": 4.0}, "yaw_half_range_rad"),
    ],
)
def test_bad_config_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        NutAssemblyConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"ring_center_radius_m": 0.03}, "around the"),
        ({"handle_half_width_m": 0.031}, "thinner than 0.06"),
        ({"ring_segments": 4}, "ring_segments"),
        ({"peg_height_m": -0.1}, "peg_height_m"),
    ],
)
def test_bad_geometry_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        NutGeometry(**kwargs)


def test_negative_seed_is_rejected(scene) -> None:
    task, model, data = scene
    with pytest.raises(ValueError, match="non-negative"):
        task.reset(model, data, -1)


def test_a_failed_end_state_is_described_in_words(scene) -> None:
    """Per-rollout failure descriptions (issue 26): what the end state shows, the same
    words from a live scene and from a stored metrics dict."""
    task, model, data = scene
    beside = _peg_xy(task) + np.array([0.0, -0.12])
    task.place_nut(model, data, np.array([*beside, TABLE_Z + 0.01]), yaw_rad=0.0)
    words = task.describe_failure(model, data)
    assert words == "the nut ends on the table, 12.0 cm from the peg"
    assert task.failure_from_metrics(task.metrics(model, data)) == words
    # Seated and untouched fails only with the gripper still commanded closed.
    task.place_nut(model, data, np.array([*_peg_xy(task), TABLE_Z + 0.01]), yaw_rad=0.3)
    assert not task.success(model, data, gripper_open=False)
    assert (
        task.describe_failure(model, data)
        == "the nut is on the peg, but the gripper had not opened"
    )
    in_hand = task.metrics(model, data) | {
        "on_peg": 0.0, "nut_touched": 1.0, "nut_height_above_table_m": 0.12,
        "nut_peg_xy_dist_m": 0.05,
    }  # fmt: skip
    assert (
        task.failure_from_metrics(in_hand) == "the nut is still in the gripper, 5.0 cm from the peg"
    )
    jammed = in_hand | {"nut_touched": 0.0, "nut_peg_xy_dist_m": 0.015, "nut_tilt_rad": 0.8}
    assert task.failure_from_metrics(jammed).startswith("the nut is jammed on the peg's top")
    tilted_in_hand = jammed | {"nut_touched": 1.0}
    assert task.failure_from_metrics(tilted_in_hand).startswith("the nut is still in the gripper")
