"""Whiteboard Erasing: ink goes only under a pressing, sliding eraser; marks per seed;
success at more than half of the mark; state and failure words for the learner."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gelloforce.sim.tasks import TASKS, make_task, simulated_task_names
from gelloforce.sim.tasks.bare_scene import bare_table_spec
from gelloforce.sim.tasks.base import TaskNotBoundError
from gelloforce.sim.tasks.ink_marks import MARK_KINDS
from gelloforce.sim.tasks.real_tasks import RealWhiteboardErasing
from gelloforce.sim.tasks.whiteboard_erasing import WhiteboardErasing, WhiteboardErasingConfig

TABLE_Z = 0.75
PROBE = "probe"


class Probe:
    """A bare-scene stand-in for the hand: a gravity-compensated carriage on three world
    slides, with the eraser fixed below it facing down. x and y follow position targets
    (stiff servos); z is pushed by a set force, or held at a height, so a test decides
    exactly how hard the felt presses and how far it slides."""

    def __init__(self, seed: int = 0, config: WhiteboardErasingConfig | None = None) -> None:
        self.task = WhiteboardErasing(config or WhiteboardErasingConfig(holder_body=PROBE))
        spec = bare_table_spec(TABLE_Z)
        carriage = spec.worldbody.add_body(name="carriage", pos=[0.0, 0.0, TABLE_Z + 0.2])
        carriage.gravcomp = 1.0
        carriage.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.005, 0, 0],
            mass=0.1,
            contype=0,
            conaffinity=0,
        )
        for axis, vec in (("x", [1, 0, 0]), ("y", [0, 1, 0]), ("z", [0, 0, 1])):
            carriage.add_joint(name=axis, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=vec, damping=30.0)
        for axis in ("x", "y"):
            act = spec.add_actuator(name=axis, target=axis, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=3000.0)
        z_servo = spec.add_actuator(name="z", target="z", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        z_servo.set_to_position(kp=3000.0)
        # The holder's z points down (the approach), as the Panda's TCP does top-down.
        holder = carriage.add_body(name=PROBE, quat=[0.0, 1.0, 0.0, 0.0])
        holder.gravcomp = 1.0
        self.task.build(spec, TABLE_Z)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.task.bind(self.model, self.data)
        self.task.reset(self.model, self.data, seed)
        self._z_qpos = self.model.joint("z").qposadr[0]
        self._z_dof = self.model.joint("z").dofadr[0]
        self._eraser_body_ids = {
            self.model.body(PROBE).id,
            self.model.body("whiteboard_erasing/eraser").id,
        }

    @property
    def board_top_z(self) -> float:
        return float(self.task.targets(self.model, self.data)["board_pos"][2])

    def carriage_z_for_face_at(self, face_z: float) -> float:
        """The carriage's slide position that puts the felt face at world ``face_z``."""
        offset = self.task.config.eraser.face_offset_m
        return face_z + offset - (TABLE_Z + 0.2)

    def place_over(self, xy: np.ndarray, face_height_m: float) -> None:
        """Put the felt ``face_height_m`` above the board at ``xy``, at rest."""
        d = self.data
        d.qpos[self.model.joint("x").qposadr[0]] = xy[0]
        d.qpos[self.model.joint("y").qposadr[0]] = xy[1]
        d.qpos[self._z_qpos] = self.carriage_z_for_face_at(self.board_top_z + face_height_m)
        d.qvel[:] = 0.0
        d.ctrl[:] = [xy[0], xy[1], d.qpos[self._z_qpos]]
        mujoco.mj_forward(self.model, d)

    def run(
        self,
        to_xy: np.ndarray,
        duration_s: float,
        press_n: float | None = None,
        face_height_m: float | None = None,
    ) -> list[float]:
        """Slide to ``to_xy`` over ``duration_s``, pressing with ``press_n`` (z servo
        slack, a set force down) or holding the face at ``face_height_m``. Returns the
        task's (low-passed) press force per step."""
        m, d = self.model, self.data
        start = d.ctrl[:2].copy()
        steps = int(round(duration_s / m.opt.timestep))
        if face_height_m is not None:
            d.ctrl[2] = self.carriage_z_for_face_at(self.board_top_z + face_height_m)
        forces = []
        for k in range(steps):
            a = min(1.0, (k + 1) / (0.8 * steps))
            d.ctrl[:2] = start + a * (np.asarray(to_xy) - start)
            d.qfrc_applied[:] = 0.0
            if press_n is not None:
                d.ctrl[2] = d.qpos[self._z_qpos]  # no servo force along z
                d.qfrc_applied[self._z_dof] = -press_n
            mujoco.mj_step(m, d)
            self.task.after_physics_step(m, d)
            forces.append(self.task.pressing_n)
        return forces


def _mark_middle(probe: Probe) -> np.ndarray:
    return probe.task.targets(probe.model, probe.data)["mark_pos"][:2]


def _full_sweep(probe: Probe, **how: float) -> list[float]:
    """Sweep the felt along x over the whole grid, out on one row and back on another
    (the felt's 13 cm long side across x; the two rows cover the grid's 15 cm in y)."""
    board = probe.task.targets(probe.model, probe.data)["board_pos"][:2]
    start, side = board - [0.1, 0.015], np.array([0.0, 0.03])
    probe.place_over(start, 0.001)
    probe.run(start, 0.3, **how)
    forces = probe.run(start + [0.2, 0.0], 2.0, **how)
    forces += probe.run(start + [0.2, 0.0] + side, 0.5, **how)
    return forces + probe.run(start + side, 2.0, **how)


def test_ink_goes_under_a_pressing_sliding_eraser() -> None:
    probe = Probe(seed=3)
    forces = _full_sweep(probe, press_n=8.0)
    weight = probe.task.config.eraser.mass_kg * 9.81  # the eraser rests on the felt too
    assert np.median(forces) == pytest.approx(8.0 + weight, rel=0.1)
    assert probe.task.erased_fraction() == 1.0
    assert probe.task.success(probe.model, probe.data)
    # Erased cells are invisible in every render; the ink that never existed stays so.
    alpha = probe.model.geom_rgba[probe.task._ink_geoms, 3]
    assert np.all(alpha == 0.0)


@pytest.mark.parametrize(
    ("how", "press"),
    [
        ({"press_n": 2.0}, 2.0),  # touching, below the 3 N threshold
        ({"face_height_m": 0.003}, 0.0),  # skimming 3 mm above the board
    ],
    ids=["light_touch", "hover"],
)
def test_no_ink_goes_without_enough_force(how, press) -> None:
    probe = Probe(seed=3)
    forces = _full_sweep(probe, **how)
    weight = probe.task.config.eraser.mass_kg * 9.81 if press else 0.0
    assert np.median(forces) == pytest.approx(press + weight, abs=0.3)
    assert probe.task.erased_fraction() == 0.0
    assert not probe.task.success(probe.model, probe.data)
    alpha = probe.model.geom_rgba[probe.task._ink_geoms, 3]
    assert alpha.sum() == probe.task.mark.sum()  # every inked cell still shows


def test_pressing_without_sliding_erases_nothing() -> None:
    probe = Probe(seed=3)
    middle = _mark_middle(probe)
    probe.place_over(middle, 0.005)
    forces = probe.run(middle, 1.0, press_n=10.0)
    assert max(forces) > 8.0
    under = probe.task.cells_under_felt(probe.model, probe.data) & probe.task.mark
    assert under.sum() >= 5  # the felt sits on ink ...
    assert probe.task.erased_fraction() == 0.0  # ... and rubs none of it off


def test_only_the_cells_the_felt_passed_over_are_erased() -> None:
    """Half a sweep: cells behind the felt's path end are erased, those ahead are not."""
    probe = Probe(seed=3)
    task = probe.task
    middle = _mark_middle(probe)
    probe.place_over(middle - [0.1, 0.0], 0.01)
    probe.run(middle - [0.1, 0.0], 0.3, press_n=8.0)
    probe.run(middle, 1.5, press_n=8.0)
    x = task.cell_positions(probe.model, probe.data)[..., 0]
    felt_x = probe.data.geom_xpos[task.felt_geom][0]
    half = task.config.eraser.face_half_m[0]
    behind = task.mark & (x < felt_x + half - 0.005)
    ahead = task.mark & (x > felt_x + half + 0.005)
    assert behind.any() and ahead.any()
    assert np.all(task.erased[behind]) and not task.erased[ahead].any()
    assert 0.0 < task.erased_fraction() < 1.0


def test_marks_vary_with_the_seed_and_repeat() -> None:
    task = WhiteboardErasing()
    layouts = [task.sample_layout(seed) for seed in range(60)]
    kinds = {kind for _xy, _yaw, kind, _mark in layouts}
    assert kinds == set(MARK_KINDS)
    marks = {mark.tobytes() for *_rest, mark in layouts}
    assert len(marks) == len(layouts)  # no two seeds drew the same mark
    for xy, _yaw, _kind, mark in layouts:
        assert mark.sum() >= task.config.min_mark_cells
        assert np.all(np.abs(xy - task.config.nominal_xy_m) <= task.config.placement_half_range_m)
    again = task.sample_layout(7)
    np.testing.assert_array_equal(again[3], layouts[7][3])
    np.testing.assert_array_equal(again[0], layouts[7][0])


def test_reset_reinks_in_place_and_is_deterministic() -> None:
    probe = Probe(seed=5)
    task, model, data = probe.task, probe.model, probe.data
    ngeom = model.ngeom
    state = task.env_state(model, data)
    _full_sweep(probe, press_n=8.0)
    assert task.erased_fraction() == 1.0
    task.reset(model, data, 6)
    assert not np.array_equal(task.env_state(model, data), state)
    task.reset(model, data, 5)
    np.testing.assert_array_equal(task.env_state(model, data), state)
    assert task.erased_fraction() == 0.0 and task.max_press_n == 0.0
    alpha = model.geom_rgba[task._ink_geoms, 3]
    np.testing.assert_array_equal(alpha, task.mark.astype(float))
    assert model.ngeom == ngeom  # same model: nothing recompiled


def test_success_needs_more_than_half_of_the_mark() -> None:
    probe = Probe(seed=2)
    task, model, data = probe.task, probe.model, probe.data
    cells = np.argwhere(task.mark)
    half = len(cells) // 2
    task.erased[tuple(cells[:half].T)] = True
    exactly_half = 2 * half == len(cells)
    assert task.success(model, data) is (not exactly_half and half > len(cells) / 2)
    task.erased[tuple(cells[: half + 1].T)] = True
    assert task.success(model, data)
    assert task.success(model, data, gripper_open=False)  # the gripper does not matter


def test_failure_descriptions_say_how_much_and_how_hard() -> None:
    probe = Probe(seed=3)
    task, model, data = probe.task, probe.model, probe.data
    assert "never touched" in task.describe_failure(model, data)
    _full_sweep(probe, press_n=2.0)
    words = task.describe_failure(model, data)
    assert "erased 0 % of the mark" in words and "never pressed harder than 2." in words
    _full_sweep(probe, press_n=8.0)
    assert task.describe_failure(model, data).startswith("not a failure")


def test_env_state_and_targets_follow_the_ink() -> None:
    probe = Probe(seed=4)
    task, model, data = probe.task, probe.model, probe.data
    names = task.env_state_names
    before = task.env_state(model, data)
    assert len(before) == len(names)
    np.testing.assert_allclose(before[:2], task.sample_layout(4)[0])
    assert before[names.index("erased_fraction")] == 0.0
    t = task.targets(model, data)
    np.testing.assert_allclose(t["mark_pos"][:2], before[2:4])
    assert t["board_pos"][2] == pytest.approx(TABLE_Z + task.config.board.top_z_m)
    np.testing.assert_allclose(t["board_normal"], [0.0, 0.0, 1.0], atol=1e-12)
    cells = task.cell_positions(model, data)[task.mark][:, :2]
    box, half = t["mark_box_pos"][:2], 0.5 * t["mark_extent_m"]
    assert np.all(np.abs(cells - box) <= half - 0.5 * task.config.board.cell_m + 1e-9)
    # Erase the half of the mark nearer the robot: the ink left moves away from it.
    x = task.cell_positions(model, data)[..., 0]
    near = task.mark & (x < before[names.index("mark_x_m")])
    task.erased |= near
    after = task.env_state(model, data)
    assert after[names.index("erased_fraction")] == pytest.approx(near.sum() / task.mark.sum())
    assert after[names.index("ink_left_x_m")] > before[names.index("ink_left_x_m")]
    np.testing.assert_allclose(after[:6], before[:6])  # the mark itself is the episode's


def test_the_eraser_needs_a_holder_and_an_unbound_task_refuses_queries() -> None:
    task = WhiteboardErasing(WhiteboardErasingConfig(holder_body="no_such_body"))
    with pytest.raises(ValueError, match="attach the eraser"):
        task.build(bare_table_spec(TABLE_Z), TABLE_Z)
    with pytest.raises(TaskNotBoundError):
        _ = WhiteboardErasing().felt_geom


def test_registry_has_the_simulated_board_and_the_real_rule_is_kept() -> None:
    assert isinstance(make_task("whiteboard_erasing"), WhiteboardErasing)
    assert "whiteboard_erasing" in simulated_task_names()
    assert TASKS["whiteboard_erasing"] is WhiteboardErasing
    real = RealWhiteboardErasing()
    assert real.name == WhiteboardErasing.name and not real.simulated
    assert real.score({"fraction_erased": 0.51}) and not real.score({"fraction_erased": 0.5})
