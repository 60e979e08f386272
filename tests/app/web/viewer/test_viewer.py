"""The Viser 3D view: geoms as meshes, telemetry -> body poses, leader ghost, drag handle, replay."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from gelloforce.app.web.viewer.geoms import geom_mesh
from gelloforce.app.web.viewer.viewer import Viewer, build_scene_model
from tests.app.browser_support import free_port

PRIMITIVES_XML = """
<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
  <worldbody>
    <geom type="plane" size="0 0 1"/>
    <body><geom type="box" size="0.1 0.2 0.3"/><geom type="sphere" size="0.1"/>
      <geom type="capsule" size="0.05 0.2"/><geom type="cylinder" size="0.05 0.2"/>
      <geom type="ellipsoid" size="0.1 0.2 0.3"/><geom type="mesh" mesh="tet"/></body>
  </worldbody>
</mujoco>
"""
HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def test_every_geom_type_becomes_a_valid_triangle_mesh() -> None:
    model = mujoco.MjModel.from_xml_string(PRIMITIVES_XML)
    for g in range(model.ngeom):
        vertices, faces = geom_mesh(model, g)
        assert vertices.ndim == 2 and vertices.shape[1] == 3 and len(faces) > 0
        assert faces.max() < len(vertices) and faces.min() >= 0
    box_v, _ = geom_mesh(model, 1)
    assert np.allclose(np.abs(box_v).max(axis=0), [0.1, 0.2, 0.3])


@pytest.fixture(scope="module")
def viewer():
    sent: list[tuple[list[float], float]] = []
    v = Viewer(
        build_scene_model("nut_assembly"),
        "127.0.0.1",
        free_port(),
        hand_target=lambda q, g: sent.append((q, g)),
    )
    v.sent = sent
    yield v
    v.stop()


def test_sample_moves_follower_frames_and_ghost_follows_the_leader(viewer: Viewer) -> None:
    model = viewer.model
    data = mujoco.MjData(model)
    data.qpos[:7] = HOME
    mujoco.mj_kinematics(model, data)
    leader = list(HOME)
    leader[0] = 0.5
    viewer.draw(list(HOME), q_leader=list(leader), object_qpos=data.qpos.tolist())
    hand = model.body("panda_hand").id
    assert np.allclose(viewer._follower_frames[hand].position, data.xpos[hand], atol=1e-6)
    ghost = np.asarray(viewer._ghost_frames[hand].position)
    assert np.linalg.norm(ghost - data.xpos[hand]) > 0.05  # the ghost is at the leader's pose
    nut = model.body("nut_assembly/nut").id
    assert nut in viewer._follower_frames and nut not in viewer._ghost_frames


def test_drag_handle_sends_joint_targets_that_reach_it(viewer: Viewer) -> None:
    model, data = viewer.model, mujoco.MjData(viewer.model)
    data.qpos[:7] = HOME
    mujoco.mj_kinematics(model, data)
    site = model.site("tcp").id
    target = data.site_xpos[site] + np.array([0.05, -0.04, -0.05])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.site_xmat[site])
    viewer._last_drag_s = 0.0
    viewer._drag(target, quat)
    q, _gripper = viewer.sent[-1]
    data.qpos[:7] = q
    mujoco.mj_kinematics(model, data)
    assert len(q) == 7 and np.linalg.norm(data.site_xpos[site] - target) < 2e-3


def test_replay_loads_a_recorded_episode(viewer: Viewer, tmp_path: Path) -> None:
    from gelloforce.episode.synthetic import write_synthetic_dataset

    (path,) = write_synthetic_dataset(tmp_path, 1, num_steps=12, cameras=("top",), image_hw=(8, 8))
    assert viewer.replay(path) == 12
    viewer.stop_replay()


def test_a_replay_moves_the_arm_as_recorded_shows_progress_and_stops(
    viewer: Viewer, tmp_path: Path
) -> None:
    """Issue 30 item 12: the drawn follower is the recording's at the replay's step (its
    hand moves over the replay), one replay at a time, Stop ends it, and a replay that
    reaches its end gives the view back to the live rig."""
    from gelloforce.app.web.viewer.replay import ReplayBusyError
    from gelloforce.episode.reader import load_episode
    from gelloforce.episode.synthetic import write_synthetic_dataset
    from tests.waiting import wait_for

    (path,) = write_synthetic_dataset(tmp_path, 1, num_steps=400, cameras=("top",), image_hw=(8, 8))
    episode = load_episode(path, load_images=False)
    model = viewer.model
    data = mujoco.MjData(model)
    hand = model.body("panda_hand").id

    def drawn_step() -> int:
        """The step whose recorded follower the view shows now (0: none matches)."""
        step = viewer.replay_status().get("step", 0)
        for candidate in (step, step - 1, step + 1):
            if not 1 <= candidate <= episode.num_steps:
                continue
            data.qpos[viewer._arm_qpos] = episode.follower_qpos[candidate - 1, :7]
            mujoco.mj_kinematics(model, data)
            if np.allclose(viewer._follower_frames[hand].position, data.xpos[hand], atol=1e-9):
                return candidate
        return 0

    assert viewer.replay(path, "demo.hdf5") == 400
    with pytest.raises(ReplayBusyError, match="replaying demo.hdf5"):
        viewer.replay(path)
    seen = {wait_for(drawn_step, 20.0, "a drawn recorded step", poll_s=0.01)}
    positions = {tuple(np.round(viewer._follower_frames[hand].position, 6))}
    while len(seen) < 3:
        step = wait_for(drawn_step, 20.0, "a drawn recorded step", poll_s=0.01)
        if step not in seen:
            seen.add(step)
            positions.add(tuple(np.round(viewer._follower_frames[hand].position, 6)))
    assert len(positions) == 3  # the hand moved between the steps drawn
    status = viewer.replay_status()
    assert status["playing"] and status["name"] == "demo.hdf5" and status["steps"] == 400
    assert 0 < status["t_s"] <= status["duration_s"] == pytest.approx(episode.timestamp_s[-1])
    assert viewer.stop_replay() and viewer.replay_status() == {"playing": False}
    assert not viewer.stop_replay()

    (short,) = write_synthetic_dataset(
        tmp_path / "short", 1, num_steps=5, cameras=("top",), image_hw=(8, 8)
    )
    viewer.replay(short)
    wait_for(lambda: not viewer.replay_status()["playing"], 20.0, "the replay's end")
    assert viewer.replaying is None


def test_a_new_browser_starts_framing_the_arm(viewer: Viewer) -> None:
    """The initial camera looks at the workspace from about 2 m, not from viser's default."""
    from gelloforce.app.web.viewer.viewer import INITIAL_CAMERA_LOOK_AT, INITIAL_CAMERA_POSITION

    camera = viewer.server.initial_camera
    assert np.allclose(camera.position, INITIAL_CAMERA_POSITION)
    assert np.allclose(camera.look_at, INITIAL_CAMERA_LOOK_AT)
    distance = np.linalg.norm(np.subtract(camera.position, camera.look_at))
    assert 1.5 < distance < 3.0


def test_replay_frames_follow_the_recorded_times_at_any_speed() -> None:
    from gelloforce.app.web.viewer.replay import Replay

    q = [[float(i)] * 7 for i in range(5)]
    replay = Replay("x", [0.0, 0.1, 0.2, 0.3, 0.4], q, q, started=100.0, speed=0.5)
    assert replay.frame(100.0)[0][0] == 0.0
    assert replay.frame(100.15)[0][0] == 0.0  # 0.075 recorded s: still step 1
    assert replay.frame(100.41)[0][0] == 2.0  # 0.205 s
    assert replay.status()["step"] == 3 and replay.status()["speed"] == 0.5
    assert replay.frame(100.81) is None  # past 0.4 s: ended
    with pytest.raises(ValueError, match="replay speed"):
        Replay("x", [0.0], q[:1], q[:1], speed=0.0)
