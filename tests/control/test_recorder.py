"""Recording through the live loop: layout, force content, exact 50 Hz, crash safety."""

from __future__ import annotations

import signal

import h5py
import numpy as np
import pytest

from gelloforce.control.clock import RealTimeClock
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.episode import (
    IncompleteEpisodeError,
    list_episodes,
    list_partial_episodes,
    load_episode,
)
from tests.waiting import wait_for

from .conftest import make_loop, press_target, spawn_control

CAMERAS = {"wrist": (24, 32), "scene": (24, 32)}


def _record_press(rig, out_dir, rate_hz=50.0, cameras=CAMERAS):
    loop = make_loop(rig, controller="fp", rate_hz=rate_hz)
    config = RecordingConfig(cameras=cameras, when_behind="wait")  # a stepped run
    recorder = EpisodeRecorder(rate_hz, config, rig)
    loop.listeners.append(recorder.on_sample)
    for _ in range(25):
        loop.tick()
    loop.engage()
    recorder.start(out_dir, {"task": "press", "controller": "fp", "k_f": 0.015, "seed": 0})
    for k in range(int(3 * rate_hz)):  # 1 s of free motion, then press for 2 s
        if k == int(rate_hz):
            rig.set_hand_target(press_target(rig), 0.0)
        loop.tick()
    return recorder.stop(True)


def test_layout_dtypes_shapes_and_force_content(rig, tmp_path):
    result = _record_press(rig, tmp_path)
    with h5py.File(result["path"]) as f:
        assert f.attrs["complete"]
        n = f["/action"].shape[0]
        assert n == result["steps"] == 150
        for name in ("qpos", "qvel", "effort"):
            assert f[f"/observations/{name}"].shape == (n, 8)
            assert f[f"/observations/{name}"].dtype == np.float32
        assert f["/action"].shape == (n, 8)
        for cam, (h, w) in CAMERAS.items():
            assert f[f"/observations/images/{cam}"].shape == (n, h, w, 3)
            assert f[f"/observations/images/{cam}"].dtype == np.uint8
    episode = load_episode(result["path"])
    assert episode.metadata["controller"] == "fp" and episode.metadata["k_f"] == 0.015
    effort = episode.effort[:, :7]
    free, contact = effort[10:45], effort[-40:]
    # In contact the torques are large, in free motion they are near zero (model error only).
    assert np.abs(contact[:, 3]).min() > 5.0
    assert np.abs(free).max() < 2.0
    assert np.abs(contact).max() > 5 * np.abs(free).max()
    # qpos is the leader, action the target sent to the follower: they track each other.
    assert np.allclose(episode.qpos[-1, :7], episode.action[-1, :7], atol=0.05)


def test_stepped_recording_is_exactly_50_hz_even_when_the_loop_runs_faster(rig, tmp_path):
    result = _record_press(rig, tmp_path, rate_hz=500.0, cameras={})
    ts = load_episode(result["path"]).timestamp_s
    assert len(ts) == 150  # 3 s at 50 Hz out of 1500 loop ticks
    assert np.allclose(np.diff(ts), 0.02, atol=1e-12)


def test_realtime_recording_keeps_50_hz(rig, tmp_path):
    loop = make_loop(rig, controller="fp")
    loop.clock = RealTimeClock(50.0)
    recorder = EpisodeRecorder(50.0, RecordingConfig())
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "rt"})
    loop.run(lambda: False, max_ticks=100)
    ts = load_episode(recorder.stop(None)["path"]).timestamp_s
    assert len(ts) == 100
    # Every tick recorded, stamped by the 50 Hz clock: never faster than 20 ms apart. A
    # loaded machine may run ticks late (41 Hz was seen with a core kept busy), which is
    # the clock's business (test_clock.py); a loop that did not pace would run far faster.
    assert 20.0 < (len(ts) - 1) / (ts[-1] - ts[0]) <= 50.0 * 1.05


def test_discard_leaves_nothing(rig, tmp_path):
    loop = make_loop(rig)
    recorder = EpisodeRecorder(50.0, RecordingConfig())
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {})
    for _ in range(20):
        loop.tick()
    recorder.discard()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="integer multiple"):
        EpisodeRecorder(75.0, RecordingConfig())


def test_an_episode_can_be_recorded_without_the_cameras(rig, tmp_path):
    """images=False: nothing is rendered in the tick (a study trial), the next episode has them."""
    renders = []

    def render(camera, width, height):
        renders.append(camera)
        return rig.render(camera, width, height)

    loop = make_loop(rig)
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), render)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "study"}, images=False)
    for _ in range(10):
        loop.tick()
    plain = load_episode(recorder.stop(True)["path"])
    assert renders == [] and plain.images == {} and plain.metadata["cameras"] == {}
    recorder.start(tmp_path, {"task": "demo"})
    for _ in range(10):
        loop.tick()
    demo = load_episode(recorder.stop(True)["path"])
    assert set(demo.images) == set(CAMERAS) and len(renders) == 20


def test_sigkilled_recorder_leaves_no_file_that_looks_complete(tmp_path):
    proc, endpoints = spawn_control("--cameras", "wrist:24x32", "--data-dir", str(tmp_path))
    try:
        from gelloforce.control.ipc import ControlClient

        client = ControlClient(endpoints, timeout_s=3)
        client.start_episode(str(tmp_path), {})
        wait_for(lambda: client.status().episode_steps >= 25, 30.0, "25 recorded ticks")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert list_episodes(tmp_path) == []
    partial = list_partial_episodes(tmp_path)
    assert len(partial) == 1
    with pytest.raises(IncompleteEpisodeError):
        load_episode(partial[0])
