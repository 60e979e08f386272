"""Door Opening: the physical latch, success on hand-placed states, mocap frame, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from gelloforce.sim.tasks.bare_scene import compile_task_scene
from gelloforce.sim.tasks.door_opening import DoorGeometry, DoorOpening, DoorOpeningConfig

TABLE_Z = 0.75
PULL_N = 20.0


@pytest.fixture
def scene() -> tuple[DoorOpening, mujoco.MjModel, mujoco.MjData]:
    task = DoorOpening()
    model, data = compile_task_scene(task, TABLE_Z, seed=0)
    return task, model, data


def _handle_dof(model: mujoco.MjModel) -> int:
    return int(model.jnt_dofadr[model.joint("door_opening/handle_hinge").id])


def _drive(
    task: DoorOpening,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    handle_target_rad: float | None,
    pull_n: float,
    steps: int = 1200,
    turn_first_steps: int = 300,
) -> None:
    """Hold the handle at a target with a stiff joint PD (a hand on the lever), then pull.

    The pull is a force at the handle's grasp point along the direction the door opens,
    recomputed every step as the door swings (what a hand pulling the handle does).
    """
    dof = _handle_dof(model)
    handle_body = model.body("door_opening/handle").id
    for i in range(steps):
        data.qfrc_applied[:] = 0.0
        if handle_target_rad is not None:
            q = data.qpos[model.jnt_qposadr[model.joint("door_opening/handle_hinge").id]]
            data.qfrc_applied[dof] = 20.0 * (handle_target_rad - q) - 0.5 * data.qvel[dof]
        if i >= turn_first_steps:
            t = task.targets(model, data)
            force = pull_n * t["pull_dir"]
            mujoco.mj_applyFT(
                model, data, force, np.zeros(3), t["handle_pos"], handle_body, data.qfrc_applied
            )
        mujoco.mj_step(model, data)


def test_latch_release_angle_is_inside_handle_range() -> None:
    cfg = DoorOpeningConfig()
    release = cfg.geometry.latch_release_rad
    assert 0.3 < release < 0.6
    assert cfg.handle_range_rad[0] < release < cfg.handle_range_rad[1]


def test_hinge_at_031_is_success_and_029_is_not(scene) -> None:
    task, model, data = scene
    xy, yaw = task.sample_pose(0)
    task.place_door(model, data, xy, yaw, hinge_rad=0.31, handle_rad=0.0)
    assert task.success(model, data)
    assert task.success(model, data, gripper_open=False)  # the gripper does not matter
    task.place_door(model, data, xy, yaw, hinge_rad=0.29, handle_rad=0.0)
    assert not task.success(model, data)
    assert task.metrics(model, data)["hinge_rad"] == pytest.approx(0.29)


def test_pulling_without_turning_the_handle_does_not_open(scene) -> None:
    task, model, data = scene
    _drive(task, model, data, handle_target_rad=None, pull_n=PULL_N)
    metrics = task.metrics(model, data)
    assert metrics["hinge_rad"] < 0.02
    assert metrics["latched"] == 1.0
    assert not task.success(model, data)


def test_turning_too_little_keeps_the_latch(scene) -> None:
    task, model, data = scene
    release = task.config.geometry.latch_release_rad
    _drive(task, model, data, handle_target_rad=release - 0.08, pull_n=PULL_N)
    assert task.metrics(model, data)["hinge_rad"] < 0.02


def test_turning_the_handle_then_pulling_opens(scene) -> None:
    task, model, data = scene
    release = task.config.geometry.latch_release_rad
    _drive(task, model, data, handle_target_rad=release + 0.1, pull_n=PULL_N)
    metrics = task.metrics(model, data)
    assert metrics["hinge_rad"] > 0.3
    assert metrics["hinge_rad"] <= 0.61  # the hinge stops at its 0.6 rad limit
    assert metrics["latched"] == 0.0
    assert task.success(model, data)


@pytest.mark.parametrize("offset_rad, opens", [(-0.03, False), (0.015, True)])
def test_door_frees_at_the_geometric_release_angle(scene, offset_rad: float, opens: bool) -> None:
    """Handle held rigidly (qpos written every step) just below / above the computed angle."""
    task, model, data = scene
    phi = task.config.geometry.latch_release_rad + offset_rad
    xy, yaw = task.sample_pose(0)
    task.place_door(model, data, xy, yaw, handle_rad=phi)
    handle = model.joint("door_opening/handle_hinge")
    handle_body = model.body("door_opening/handle").id
    for _ in range(800):
        data.qpos[handle.qposadr[0]] = phi
        data.qvel[handle.dofadr[0]] = 0.0
        data.qfrc_applied[:] = 0.0
        t = task.targets(model, data)
        mujoco.mj_applyFT(
            model,
            data,
            PULL_N * t["pull_dir"],
            np.zeros(3),
            t["handle_pos"],
            handle_body,
            data.qfrc_applied,
        )
        mujoco.mj_step(model, data)
    assert task.success(model, data) is opens


def test_handle_spring_returns_it_to_rest(scene) -> None:
    task, model, data = scene
    xy, yaw = task.sample_pose(0)
    task.place_door(model, data, xy, yaw, handle_rad=0.9)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert task.metrics(model, data)["handle_rad"] == pytest.approx(0.0, abs=0.01)


def test_hinge_works_in_a_moved_and_turned_mocap_frame(scene) -> None:
    task, model, data = scene
    yaw = 0.25
    task.place_door(model, data, np.array([0.62, 0.08]), yaw)
    t = task.targets(model, data)
    np.testing.assert_allclose(t["frame_pos"], [0.62, 0.08, TABLE_Z])
    np.testing.assert_allclose(t["hinge_axis"], [0.0, 0.0, 1.0], atol=1e-12)
    w = task.config.geometry.panel_half_width_m
    expected_hinge_xy = np.array([0.62, 0.08]) + w * np.array([math.sin(yaw), -math.cos(yaw)])
    np.testing.assert_allclose(t["hinge_pos"][:2], expected_hinge_xy, atol=1e-12)
    # The door faces the robot (-x turned by yaw) and opens toward it.
    np.testing.assert_allclose(t["door_normal"], [-math.cos(yaw), -math.sin(yaw), 0.0], atol=1e-12)
    assert float(t["pull_dir"] @ t["door_normal"]) > 0.9

    _drive(task, model, data, handle_target_rad=0.6, pull_n=PULL_N)
    hinge = task.metrics(model, data)["hinge_rad"]
    assert hinge > 0.3
    door = model.body("door_opening/door").id
    door_x = data.xmat[door].reshape(3, 3)[:, 0]
    assert math.atan2(door_x[1], door_x[0]) == pytest.approx(yaw + hinge, abs=1e-6)
    # The frame itself never moved.
    np.testing.assert_allclose(task.targets(model, data)["frame_pos"], [0.62, 0.08, TABLE_Z])


def test_targets_directions_are_unit_and_consistent(scene) -> None:
    task, model, data = scene
    t = task.targets(model, data)
    for key in (
        "handle_axis",
        "handle_press_dir",
        "lever_dir",
        "hinge_axis",
        "pull_dir",
        "door_normal",
    ):
        assert np.linalg.norm(t[key]) == pytest.approx(1.0), key
    assert t["handle_press_dir"][2] == pytest.approx(-1.0)  # unlatching pushes the lever down
    assert float(t["handle_axis"] @ t["door_normal"]) == pytest.approx(-1.0)
    assert t["latched"] == 1.0
    assert t["handle_pos"][2] == pytest.approx(TABLE_Z + 0.16)
    # The grasp point sits in front of the door, toward the robot.
    assert float((t["handle_pos"] - t["hinge_pos"]) @ t["door_normal"]) > 0.05


def test_reset_draws_pose_from_seed_in_range(scene) -> None:
    task, model, data = scene
    cfg = task.config
    for seed in range(20):
        task.reset(model, data, seed)
        xy, yaw = task.sample_pose(seed)
        t = task.targets(model, data)
        np.testing.assert_allclose(t["frame_pos"][:2], xy)
        assert cfg.frame_x_range_m[0] <= xy[0] <= cfg.frame_x_range_m[1]
        assert cfg.frame_y_range_m[0] <= xy[1] <= cfg.frame_y_range_m[1]
        assert abs(yaw - cfg.nominal_yaw_rad) <= cfg.yaw_half_range_rad
        # Handle within the Panda's comfortable workspace.
        assert 0.4 <= t["handle_pos"][0] <= 0.7 and abs(t["handle_pos"][1]) <= 0.2


def _episode(task: DoorOpening, model, data, seed: int) -> np.ndarray:
    mujoco.mj_resetData(model, data)
    task.reset(model, data, seed)
    _drive(task, model, data, handle_target_rad=0.6, pull_n=PULL_N, steps=600)
    return np.concatenate([data.qpos, data.qvel, data.mocap_pos.ravel(), data.mocap_quat.ravel()])


def test_same_seed_same_episode_and_reset_without_rebuilding(scene) -> None:
    task, model, data = scene
    first = _episode(task, model, data, seed=4)
    assert task.metrics(model, data)["hinge_rad"] > 0.1  # something happened
    other = _episode(task, model, data, seed=8)
    again = _episode(task, model, data, seed=4)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_reset_closes_and_latches_an_open_door(scene) -> None:
    task, model, data = scene
    _drive(task, model, data, handle_target_rad=0.6, pull_n=PULL_N)
    assert task.success(model, data)
    task.reset(model, data, 1)  # no mj_resetData: reset alone restores the task
    m = task.metrics(model, data)
    assert m["hinge_rad"] == 0.0 and m["handle_rad"] == 0.0 and m["latched"] == 1.0
    _drive(task, model, data, handle_target_rad=None, pull_n=PULL_N)
    assert task.metrics(model, data)["hinge_rad"] < 0.02


def test_ranges_are_radians_even_in_a_degree_spec() -> None:
    """MjSpec defaults to degrees; a task must not turn 0.6 rad into 0.6 degrees."""
    task = DoorOpening()
    spec = mujoco.MjSpec()
    assert spec.compiler.degree
    task.build(spec, 0.0)
    model = spec.compile()
    np.testing.assert_allclose(model.joint("door_opening/hinge").range, [0.0, 0.6])
    np.testing.assert_allclose(model.joint("door_opening/handle_hinge").range, [0.0, 1.0])
    assert model.qpos_spring[model.joint("door_opening/handle_hinge").qposadr[0]] == pytest.approx(
        -0.2
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"hinge_range_rad": (0.1, 0.4)}, "start at 0"),
        ({"success_hinge_rad": 0.7}, "inside the hinge range"),
        ({"handle_range_rad": (0.0, 0.3)}, "could never open"),
        ({"hinge_damping_nms": 0.0}, "hinge_damping_nms"),
        ({"frame_y_range_m": (0.1, -0.1)}, "low <= high"),
    ],
)
def test_bad_config_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DoorOpeningConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lever_half_section_m": 0.04}, "thinner than 0.06"),
        ({"bolt_length_m": 0.03}, "reach past the door edge"),
        ({"panel_half_width_m": -0.1}, "panel_half_width_m"),
    ],
)
def test_bad_geometry_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DoorGeometry(**kwargs)


def test_a_failed_end_state_is_described_in_words(scene) -> None:
    """Per-rollout failure descriptions (issue 26): latched with the handle untouched,
    turned short of release, or unlatched but not swung far enough."""
    task, model, data = scene
    xy, yaw = task.sample_pose(0)
    release = task.config.geometry.latch_release_rad
    task.place_door(model, data, xy, yaw, hinge_rad=0.0, handle_rad=0.0)
    assert "hardly turned (0 % of the release): still latched" in task.describe_failure(model, data)
    task.place_door(model, data, xy, yaw, hinge_rad=0.0, handle_rad=0.6 * release)
    assert task.describe_failure(model, data) == (
        "the handle was turned 60 % of the way to release: still latched"
    )
    stored = task.metrics(model, data) | {"latched": 1.0}
    just_short = task.failure_from_metrics(stored | {"handle_turn_fraction": 0.9996})
    assert just_short == "the handle stopped just short of release (99.9 %): still latched"
    assert "hardly turned (49 %" in task.failure_from_metrics(
        stored | {"handle_turn_fraction": 0.496}
    )
    task.place_door(model, data, xy, yaw, hinge_rad=0.15, handle_rad=0.0)
    words = task.describe_failure(model, data)
    assert words == "unlatched, but the door swung only 50 % of the angle needed"
    assert task.failure_from_metrics(task.metrics(model, data)) == words
    task.place_door(model, data, xy, yaw, hinge_rad=0.31, handle_rad=0.0)
    assert task.describe_failure(model, data) == "not a failure: the door is open"
