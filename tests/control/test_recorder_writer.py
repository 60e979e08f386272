"""The recorder's writer thread: a slow writer never stalls the tick, and loses nothing.

The slow file system stand-in is a frame source whose pixels wait for a gate: the
writer thread is stuck on its first row for as long as the test holds the gate, exactly
as it would be on a stalled disk or a render that hangs. The tick's side is driven by
the test thread, so "never stalls" is checked by the tick returning, not by a clock.
"""

from __future__ import annotations

import errno
import os
import re
import threading
from pathlib import Path

import numpy as np
import pytest

from gelloforce.control import messages as msg
from gelloforce.control.ipc import ControlClient, ControlEndpoints
from gelloforce.control.process import ControlProcess, ControlProcessConfig
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.control.recording_worker import RESERVE_BYTES
from gelloforce.episode import list_episodes, load_episode, verify_episode
from gelloforce.episode.salvage import salvage_folder
from tests.waiting import wait_for

from .conftest import free_port, make_loop

CAMERAS = {"wrist": (24, 32)}


class GatedFrames:
    """The rig's frame source, with the writer's side held at a gate."""

    def __init__(self, rig) -> None:
        self.rig = rig
        self.gate = threading.Event()
        self.rendered = 0

    def frame_snapshot(self) -> object:
        return self.rig.frame_snapshot()

    def render_snapshot(self, snapshot, camera, width, height):
        if not self.gate.wait(timeout=60.0):
            raise TimeoutError("the test never opened the gate")
        self.rendered += 1
        return self.rig.render_snapshot(snapshot, camera, width, height)

    def release_render_thread(self) -> None:
        self.rig.release_render_thread()


def _moving(rig, loop, k: int) -> None:
    """A hand that keeps moving, so every tick's image differs from the last."""
    target = rig.hand_target().copy()
    target[0] += 0.002 * np.sin(k / 5)
    rig.set_hand_target(target, 0.0)
    loop.tick()


def test_a_stalled_writer_never_stalls_the_tick_and_loses_no_sample(rig, tmp_path):
    frames = GatedFrames(rig)
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "stall"})
    for k in range(120):  # 2.4 s of recording while the writer cannot write one row
        _moving(rig, loop, k)
    assert recorder.steps == 120 and recorder.dropped == 0
    assert recorder.backlog == 120 and frames.rendered == 0
    stopping = recorder.request_stop(True)  # at the tick boundary: no wait here
    assert not stopping.done() and not recorder.recording
    for k in range(10):  # the loop goes on while the episode is being finished
        _moving(rig, loop, k)
    frames.gate.set()
    result = stopping.result(timeout=60)
    recorder.close()
    assert result["steps"] == 120 and result["dropped"] == 0
    episode = load_episode(result["path"])
    assert len(episode.timestamp_s) == 120
    assert np.allclose(np.diff(episode.timestamp_s), 0.02, atol=1e-9)
    assert "dropped_steps" not in episode.metadata


def test_a_full_backlog_drops_rows_counts_them_and_says_so_in_the_episode(rig, tmp_path):
    frames = GatedFrames(rig)
    config = RecordingConfig(cameras=CAMERAS, backlog_s=0.1)  # 5 rows
    recorder = EpisodeRecorder(50.0, config, frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "full"})
    for k in range(20):
        _moving(rig, loop, k)
    assert (recorder.steps, recorder.dropped) == (5, 15)
    stopping = recorder.request_stop(True)
    frames.gate.set()
    result = stopping.result(timeout=60)
    recorder.close()
    assert (result["steps"], result["dropped"]) == (5, 15)
    assert load_episode(result["path"]).metadata["dropped_steps"] == 15


def test_a_stepped_run_waits_for_the_writer_instead_of_dropping(rig, tmp_path):
    frames = GatedFrames(rig)
    config = RecordingConfig(cameras=CAMERAS, backlog_s=0.1, when_behind="wait")
    recorder = EpisodeRecorder(50.0, config, frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "wait"})
    ticking = threading.Thread(target=lambda: [_moving(rig, loop, k) for k in range(20)])
    ticking.start()
    wait_for(lambda: recorder.backlog == 5, 30.0, "a full backlog")
    assert ticking.is_alive() and recorder.steps == 5  # the tick waits for room
    frames.gate.set()
    ticking.join(timeout=60)
    result = recorder.stop(True)
    recorder.close()
    assert (result["steps"], result["dropped"]) == (20, 0)


def test_images_made_from_snapshots_are_those_of_the_tick(rig, tmp_path):
    """The writer renders from the tick's snapshot on its own thread and copies of the
    scene, seconds after the physics moved on: what a render in the tick shows. Not
    bit for bit: after ``mj_step`` the live data's body poses are those of the step's
    start (1 ms earlier), the snapshot's those of its ``qpos``; a few pixels differ by
    one level."""
    frames = GatedFrames(rig)
    snapshot_recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), frames)
    in_tick = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), rig.render)
    loop = make_loop(rig)
    loop.listeners += [snapshot_recorder.on_sample, in_tick.on_sample]
    snapshot_recorder.start(tmp_path / "snap", {})
    in_tick.start(tmp_path / "tick", {})
    for k in range(30):
        _moving(rig, loop, k)
    stopping = snapshot_recorder.request_stop(True)
    frames.gate.set()
    a = load_episode(stopping.result(timeout=60)["path"]).images["wrist"]
    b = load_episode(in_tick.stop(True)["path"]).images["wrist"]
    snapshot_recorder.close()
    in_tick.close()
    assert a.shape == b.shape == (30, 24, 32, 3)
    assert np.abs(np.diff(b.astype(int), axis=0)).max() > 0  # the scene did move
    diff = np.abs(a.astype(int) - b.astype(int))
    assert diff.max() <= 1 and np.count_nonzero(diff) < 1e-3 * diff.size


def test_a_writer_failure_ends_the_episode_not_the_loop(rig, tmp_path):
    calls = {"n": 0}

    class Failing(GatedFrames):
        def render_snapshot(self, snapshot, camera, width, height):
            calls["n"] += 1
            if calls["n"] > 3:
                raise OSError(28, "No space left on device")
            return super().render_snapshot(snapshot, camera, width, height)

    frames = Failing(rig)
    frames.gate.set()
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {})
    ticks = 0
    while recorder.recording:
        _moving(rig, loop, ticks)
        ticks += 1
        assert ticks < 5000, "the writer's failure never reached the tick"
    assert "recording aborted after 3 steps" in recorder.aborted
    assert f"the data disk is full ({tmp_path}: " in recorder.aborted  # said in words
    with pytest.raises(RuntimeError, match="the data disk is full"):
        recorder.stop(True)
    recorder.close()
    assert list_episodes(tmp_path) == []


def _a_disk_the_episode_fills(monkeypatch, folder: Path, budget: int) -> None:
    """``statvfs`` of ``folder`` as on a disk that only the episode writes to: the free
    space that the writer's own check reads (and the abort message reports) is
    ``RESERVE_BYTES + budget`` at the first row, less what the folder's files have grown
    by since. Every other path is the real file system's."""
    real = os.statvfs
    start: list[int] = []

    def used() -> int:
        return sum(p.stat().st_size for p in folder.iterdir() if p.is_file())

    def statvfs(path):
        stat = real(path)
        if Path(path).resolve() != folder.resolve():
            return stat
        if not start:
            start.append(used())
        free = max(RESERVE_BYTES + budget - (used() - start[0]), 0) // stat.f_frsize
        return os.statvfs_result((*stat[:3], free, free, *stat[5:]))

    monkeypatch.setattr(os, "statvfs", statvfs)


def test_a_full_disk_keeps_the_rows_recorded_for_salvage(rig, tmp_path, monkeypatch):
    """The disk fills mid-episode: the writer refuses the next row while its file is
    whole, and the recorder keeps that file (it deleted it: every row of the recording
    was lost) and says where it is; salvage makes it an episode with every row written."""
    folder = tmp_path / "episodes"
    folder.mkdir()
    _a_disk_the_episode_fills(monkeypatch, folder, budget=200_000)
    frames = GatedFrames(rig)
    frames.gate.set()
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS, when_behind="wait"), frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(folder, {"task": "full disk"})
    ticks = 0
    while recorder.recording:
        _moving(rig, loop, ticks)
        ticks += 1
        assert ticks < 2000, "the disk never filled"
    why = recorder.aborted
    partial = folder / "episode_0.hdf5.partial"
    steps = int(re.match(r"recording aborted after (\d+) steps: ", why).group(1))
    assert 50 < steps < ticks  # after the first checkpoint, with rows held in memory
    assert f"the data disk is full ({folder}: " in why
    assert f"{steps} steps are kept in {partial}" in why
    assert f"gelloforce dataset salvage {partial}" in why
    with pytest.raises(RuntimeError, match="steps are kept in"):
        recorder.stop(True)
    recorder.close()
    assert list_episodes(folder) == [] and [p.name for p in folder.iterdir()] == [partial.name]

    monkeypatch.undo()  # space freed
    [result] = salvage_folder(folder)
    assert result.episode == folder / "episode_0.hdf5" and result.steps == steps, result
    assert "the data disk is full" in result.reason
    assert verify_episode(result.episode)
    episode = load_episode(result.episode)
    assert episode.num_steps == steps and episode.images["wrist"].shape == (steps, 24, 32, 3)
    assert np.allclose(np.diff(episode.timestamp_s), 0.02, atol=1e-9)
    meta = episode.metadata
    assert meta["interrupted"] and not meta["success"] and meta["task"] == "full disk"
    assert "the data disk is full" in meta["interrupted_reason"]


def test_a_finish_whose_rename_fails_keeps_the_episode_and_says_where(rig, tmp_path, monkeypatch):
    """The file is complete once closed: a failed rename must not make the recorder
    discard it (it did, while its message said "kept"); salvage publishes it whole."""
    frames = GatedFrames(rig)
    frames.gate.set()
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS, when_behind="wait"), frames)
    loop = make_loop(rig)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "rename"})
    for k in range(60):
        _moving(rig, loop, k)
    final = tmp_path / "episode_0.hdf5"
    partial = tmp_path / "episode_0.hdf5.partial"
    real_replace = os.replace

    def replace(src, dst, *args, **kwargs):
        if Path(dst) == final:
            raise OSError(errno.EIO, "Input/output error")
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(RuntimeError) as raised:
        recorder.stop(True)
    recorder.close()
    monkeypatch.undo()
    assert f"kept as {partial}" in str(raised.value) and partial.is_file()
    assert "Input/output error" in str(raised.value)
    [result] = salvage_folder(tmp_path)
    assert result.episode == final and result.steps == 60, result
    episode = load_episode(final)
    assert episode.num_steps == 60 and episode.metadata["success"] is True
    assert "interrupted" not in episode.metadata


def test_the_control_loop_ticks_on_while_a_stop_waits_for_a_stalled_writer(
    rig, tmp_path, monkeypatch
):
    """Through the command socket, as the web app stops an episode: the loop keeps
    ticking while the writer is stuck, the reply waits for the file, and a writer stuck
    past the command's timeout is answered as a timeout, naming the recorder."""
    gate = threading.Event()
    render = rig.follower.render_snapshot

    def stalled(snapshot, camera, width, height):
        gate.wait(timeout=120)
        return render(snapshot, camera, width, height)

    monkeypatch.setattr(rig.follower, "render_snapshot", stalled)
    endpoints = ControlEndpoints(
        f"tcp://127.0.0.1:{free_port()}",
        f"tcp://127.0.0.1:{free_port()}",
        keys_dir=str(tmp_path / "keys"),
    )
    config = ControlProcessConfig(
        endpoints=endpoints,
        clock="realtime",
        data_dir=tmp_path,
        recording=RecordingConfig(cameras=CAMERAS),
    )
    process = ControlProcess(rig, config, "press", sim=True)
    ready = threading.Event()
    runner = threading.Thread(target=process.run, kwargs={"ready": ready.set}, daemon=True)
    runner.start()
    assert ready.wait(30)
    client = ControlClient(endpoints, timeout_s=5)
    try:
        client.start_episode(str(tmp_path), {})
        wait_for(lambda: client.status().episode_steps >= 10, 30.0, "10 recorded ticks")
        monkeypatch.setattr(msg.StopEpisode, "timeout_s", 1.0)
        tick_before = client.status().tick
        with pytest.raises(Exception, match="recorder did not complete 'stop_episode'"):
            client.stop_episode(True)
        status = client.status()
        assert status.tick > tick_before + 10  # the loop ticked through the stop
        assert not status.recording
        gate.set()
        wait_for(lambda: list_episodes(tmp_path), 60.0, "the episode, written after all")
        assert load_episode(list_episodes(tmp_path)[0]).num_steps >= 10
    finally:
        gate.set()
        process.request_stop()
        runner.join(timeout=30)
        client.close()


def test_starting_an_episode_checks_its_folder_off_the_loops_thread(rig, tmp_path):
    """Resolving out_dir (symlinks: filesystem calls that can wait on a slow or network
    disk) happens on the command thread; the loop's thread only flips the recorder on at
    a tick boundary, with the metadata of what it runs then."""
    endpoints = ControlEndpoints(f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}")
    config = ControlProcessConfig(endpoints=endpoints, clock="realtime", data_dir=tmp_path)
    process = ControlProcess(rig, config, "press", sim=True)
    checked_on: list[str] = []
    confined = process._confined

    def recording_thread(out_dir):
        checked_on.append(threading.current_thread().name)
        return confined(out_dir)

    process._confined = recording_thread
    ready = threading.Event()
    runner = threading.Thread(
        target=process.run, kwargs={"ready": ready.set}, name="control-loop", daemon=True
    )
    runner.start()
    assert ready.wait(30)
    client = ControlClient(endpoints, timeout_s=5)
    try:
        opened = client.start_episode(str(tmp_path / "episodes"), {"note": "x"})
        from pathlib import Path

        assert Path(opened.path).parent == (tmp_path / "episodes").resolve()
        assert checked_on and "control-loop" not in checked_on
        wait_for(lambda: client.status().episode_steps >= 5, 30.0, "5 recorded ticks")
        written = client.stop_episode(True)
        episode = load_episode(written.path)
        assert episode.metadata["note"] == "x" and episode.metadata["controller"]
        with pytest.raises(Exception, match="inside the data directory"):
            client.start_episode("/tmp/elsewhere", {})
    finally:
        process.request_stop()
        runner.join(timeout=30)
        client.close()
