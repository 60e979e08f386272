"""The tasks inside the full Panda workcell (sim/panda_scene.py) and under the simulated arm."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gelloforce.control.follower.panda_constants import ARM_JOINT_NAMES, Q_MAX_RAD, Q_MIN_RAD
from gelloforce.sim.panda_scene import TABLE_TOP_Z, build_panda_spec, set_home
from gelloforce.sim.sim_follower import SimFollowerConfig, SimPandaFollower
from gelloforce.sim.tasks import (
    DoorOpening,
    DrawerOpening,
    NutAssembly,
    SimTask,
    WhiteboardErasing,
)


def _scene(task: SimTask, seed: int = 0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = build_panda_spec(extras=[lambda s: task.build(s, TABLE_TOP_Z)])
    model = spec.compile()
    data = mujoco.MjData(model)
    task.bind(model, data)
    set_home(model, data)
    task.reset(model, data, seed)
    return model, data


@pytest.mark.parametrize("task_cls", [NutAssembly, DoorOpening, DrawerOpening, WhiteboardErasing])
def test_task_builds_in_the_workcell_without_touching_the_robot(task_cls) -> None:
    task = task_cls()
    model, data = _scene(task, seed=3)
    robot_bodies = {model.body(n).id for n in ("panda_link0", "panda_hand")}
    assert robot_bodies  # the robot is there
    for g1, g2 in data.contact.geom[: data.ncon]:
        names = (model.geom(int(g1)).name, model.geom(int(g2)).name)
        assert not any(n.startswith(task.name) for n in names), names


def test_hand_placed_success_checks_hold_in_the_workcell() -> None:
    nut = NutAssembly()
    model, data = _scene(nut)
    peg = np.array(nut.config.peg_xy_m)
    nut.place_nut(model, data, np.array([*peg, TABLE_TOP_Z + 0.01]), yaw_rad=0.2)
    assert nut.success(model, data)
    nut.place_nut(model, data, np.array([peg[0], peg[1] - 0.15, TABLE_TOP_Z + 0.01]), 0.2)
    assert not nut.success(model, data)

    door = DoorOpening()
    model, data = _scene(door)
    xy, yaw = door.sample_pose(0)
    door.place_door(model, data, xy, yaw, hinge_rad=0.31)
    assert door.success(model, data)
    door.place_door(model, data, xy, yaw, hinge_rad=0.29)
    assert not door.success(model, data)


def _ik(model, scratch, q0, pos, rot, iters: int = 400) -> np.ndarray:
    """Damped least-squares IK of the ``tcp`` site (a stand-in for the scripted expert)."""
    site = model.site("tcp").id
    qadr = [model.joint(n).qposadr[0] for n in ARM_JOINT_NAMES]
    dofs = [model.joint(n).dofadr[0] for n in ARM_JOINT_NAMES]
    jac_p, jac_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    q = q0.copy()
    for _ in range(iters):
        scratch.qpos[qadr] = q
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        cur = scratch.site_xmat[site].reshape(3, 3)
        err = np.concatenate(
            [
                pos - scratch.site_xpos[site],
                0.5 * sum(np.cross(cur[:, i], rot[:, i]) for i in range(3)),
            ]
        )
        if np.linalg.norm(err) < 1e-5:
            break
        mujoco.mj_jacSite(model, scratch, jac_p, jac_r, site)
        jac = np.vstack([jac_p, jac_r])[:, dofs]
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
        dq *= min(1.0, 0.2 / max(float(np.abs(dq).max()), 1e-12))
        q = np.clip(q + dq, Q_MIN_RAD + 0.02, Q_MAX_RAD - 0.02)
    return q


@pytest.mark.parametrize("seed", [0, 3])
def test_simulated_panda_carries_the_nut_onto_the_peg(seed: int) -> None:
    """Grasp the handle from above, lift, carry, lower around the peg, release: success.

    Runs through the real simulated follower (joint impedance at 1 kHz, 50 Hz commands),
    so it checks that the nut is graspable by the Panda hand and that ``targets`` gives
    what a scripted expert needs.
    """
    task = NutAssembly()
    follower = SimPandaFollower(
        SimFollowerConfig(scene_extras=(lambda s: task.build(s, TABLE_TOP_Z),))
    )
    model, data = follower.model, follower.data
    task.bind(model, data)
    follower.reset()
    task.reset(model, data, seed)
    scratch = mujoco.MjData(model)
    t = task.targets(model, data)
    closing = t["grasp_closing_axis"]
    home_y = data.site("tcp").xmat.reshape(3, 3)[:, 1]
    if closing @ home_y < 0:  # pick the finger direction nearer the wrist's home
        closing = -closing
    down = np.array([0.0, 0.0, -1.0])
    rot = np.column_stack([np.cross(closing, down), closing, down])
    q = follower.state().q_rad

    def move(pos: np.ndarray, gripper: float, duration_s: float) -> None:
        nonlocal q
        goal = _ik(model, scratch, q, pos, rot)
        ticks = int(duration_s / 0.02)
        start = q.copy()
        for i in range(ticks):
            alpha = min(1.0, (i + 1) / (0.7 * ticks))
            follower.command(start + alpha * (goal - start), gripper)
            follower.advance(0.02)
        q = goal

    up = np.array([0.0, 0.0, 1.0])
    handle = t["handle_pos"]
    move(handle + 0.12 * up, 0.0, 1.5)
    move(handle, 0.0, 1.0)
    move(handle, 1.0, 0.6)
    move(handle + 0.15 * up, 1.0, 1.0)
    lifted = task.metrics(model, data)
    assert lifted["nut_height_above_table_m"] > 0.1
    assert lifted["nut_tilt_rad"] < 0.1  # the pinch holds the ring level
    assert lifted["nut_touched"] == 1.0
    place = task.targets(model, data)["place_handle_pos"]
    move(place + 0.13 * up, 1.0, 1.5)
    move(place + 0.02 * up, 1.0, 1.0)
    assert not task.success(model, data, gripper_open=False)
    move(place + 0.02 * up, 0.0, 0.5)
    move(place + 0.15 * up, 0.0, 1.0)
    assert task.success(model, data)
    assert task.success(model, data, gripper_open=True)


def test_the_eraser_goes_with_the_hand_and_touches_the_board_only() -> None:
    """Pressed down on the board by the simulated arm (joint impedance at 1 kHz, the
    task's hook after every step), the felt presses and slides; the fingers closed on the
    handle and the links never touch the eraser (it has the robot's collision classes)."""
    task = WhiteboardErasing()
    follower = SimPandaFollower(
        SimFollowerConfig(scene_extras=(lambda s: task.build(s, TABLE_TOP_Z),))
    )
    model, data = follower.model, follower.data
    task.bind(model, data)
    follower.step_hooks.append(task.after_physics_step)
    follower.reset()
    task.reset(model, data, 2)
    scratch = mujoco.MjData(model)
    t = task.targets(model, data)
    rot = data.site("tcp").xmat.reshape(3, 3).copy()  # home: pointing down
    offset = float(t["eraser_face_offset_m"])
    q = follower.state().q_rad
    mark = t["mark_pos"]

    def move(felt_at: np.ndarray, duration_s: float, gripper: float = 0.6) -> None:
        nonlocal q
        goal = _ik(model, scratch, q, felt_at + [0.0, 0.0, offset], rot)
        ticks = int(duration_s / 0.02)
        start = q.copy()
        for i in range(ticks):
            alpha = min(1.0, (i + 1) / (0.7 * ticks))
            follower.command(start + alpha * (goal - start), gripper)
            follower.advance(0.02)
        q = goal

    move(mark + [-0.08, 0.0, 0.05], 2.0)
    felt = data.geom_xpos[task.felt_geom]
    assert felt[2] == pytest.approx(mark[2] + 0.05, abs=0.01)  # the eraser came along
    move(mark + [-0.08, 0.0, -0.01], 1.0)  # 1 cm into the board: the arm's stiffness presses
    assert task.pressing_n > task.config.erase_force_n
    move(mark + [0.08, 0.0, -0.01], 3.0)
    assert task.erased_fraction() > 0.5
    eraser = model.body("whiteboard_erasing/eraser").id
    robot = {model.body(n).id for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger")}
    for g1, g2 in data.contact.geom[: data.ncon]:
        bodies = {int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])}
        assert not (eraser in bodies and bodies & robot), bodies
