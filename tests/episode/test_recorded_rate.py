"""A dataset says the rate it really has (issue 30, item 11).

The loop is slowed on purpose: a listener that sleeps 30 ms in every tick of a 50 Hz
real-time loop. No machine can then tick faster than 33 Hz, so the episode's rows come
at most at that rate whatever machine runs the test, while its metadata asks for 50 Hz.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import pytest

from gelloforce.app.web.supervisor import slow_loop_text
from gelloforce.control.clock import RealTimeClock, SteppedClock
from gelloforce.control.ipc import ControlClient, ControlEndpoints
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.control.process import ControlProcess, ControlProcessConfig
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.episode import load_episode
from gelloforce.episode.info import dataset_info
from gelloforce.sim.rig import SimRigConfig, build_sim_rig
from tests.app.browser_support import free_port
from tests.waiting import wait_for


@pytest.fixture(scope="module")
def rig():
    rig = build_sim_rig(SimRigConfig(task=None))
    yield rig
    rig.close()


def _record(rig, tmp_path, clock, slow_s: float, ticks: int):
    loop = TeleopLoop.for_rig(rig, LoopConfig(rate_hz=50.0), clock=clock)
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras={}), None)
    if slow_s:
        loop.listeners.append(lambda _sample: time.sleep(slow_s))
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "rate", "rate_hz": 50.0})
    loop.run(lambda: False, max_ticks=ticks)
    result = recorder.stop(True)
    recorder.close()
    return result


def test_a_slowed_loop_records_its_real_rate_and_dataset_info_says_so(rig, tmp_path):
    result = _record(rig, tmp_path, RealTimeClock(50.0), slow_s=0.03, ticks=40)
    episode = load_episode(result["path"], load_images=False)
    measured = episode.metadata["measured_rate_hz"]
    assert episode.metadata["rate_hz"] == 50.0  # what was asked for stays on record
    assert measured <= 1 / 0.03 + 0.5  # a 30 ms tick cannot come 50 times a second
    steps = episode.metadata["num_steps"]
    assert measured == pytest.approx((steps - 1) / episode.metadata["duration_s"])

    info = dataset_info(tmp_path)
    assert info.missed_rate == [Path(result["path"]).name]
    assert info.measured_rate_hz[1] == pytest.approx(measured)
    text = info.format()
    assert "rate_hz: [50.0] asked" in text
    assert f"measured rate: {measured:.1f} Hz mean" in text
    assert "SLOW: 1 episode(s) recorded below the rate they asked for" in text


def test_a_stepped_recording_has_exactly_its_rate(rig, tmp_path):
    result = _record(rig, tmp_path, SteppedClock(50.0), slow_s=0.0, ticks=30)
    info = dataset_info(tmp_path)
    assert info.measured_rate_hz == pytest.approx([50.0, 50.0, 50.0])
    assert info.missed_rate == []
    assert "SLOW" not in info.format()
    assert load_episode(result["path"], load_images=False).metadata["measured_rate_hz"] == (
        pytest.approx(50.0)
    )


def test_a_loop_faster_than_its_recording_is_read_at_the_rows_rate(rig, tmp_path):
    """A 100 Hz loop keeping every second tick: its rows come at 50 Hz, and what turns
    rows into time (the rate check, training's rollout rate, the LeRobot export's fps)
    reads 50, not the loop's 100."""
    from gelloforce.episode import recorded_rate_hz
    from gelloforce.learning.lerobot_format.export import _Layout

    loop = TeleopLoop.for_rig(rig, LoopConfig(rate_hz=100.0), clock=SteppedClock(100.0))
    recorder = EpisodeRecorder(100.0, RecordingConfig(cameras={}, record_hz=50.0), None)
    loop.listeners.append(recorder.on_sample)
    recorder.start(tmp_path, {"task": "rate", "rate_hz": 100.0})
    loop.run(lambda: False, max_ticks=60)
    path = recorder.stop(True)["path"]
    recorder.close()
    episode = load_episode(path, load_images=False)
    assert (episode.metadata["rate_hz"], episode.metadata["record_hz"]) == (100.0, 50.0)
    info = dataset_info(tmp_path)
    assert info.rate_hz == [50.0] and info.missed_rate == []
    assert info.measured_rate_hz[1] == pytest.approx(50.0)
    assert recorded_rate_hz([path]) == 50.0
    assert _Layout.of(episode).fps == 50


def test_the_console_says_when_the_loop_misses_its_rate(rig, tmp_path):
    """A real control process whose loop is slowed by the same 30 ms listener: its status,
    over the command socket, makes the consoles' health list the slow loop."""

    endpoints = ControlEndpoints(
        f"tcp://127.0.0.1:{free_port()}",
        f"tcp://127.0.0.1:{free_port()}",
        keys_dir=str(tmp_path / "k"),
    )
    config = ControlProcessConfig(endpoints=endpoints, clock="realtime", data_dir=tmp_path)
    process = ControlProcess(rig, config, "slow", sim=True)
    process.loop.listeners.append(lambda _sample: time.sleep(0.03))
    ready = threading.Event()
    runner = threading.Thread(target=process.run, kwargs={"ready": ready.set}, daemon=True)
    runner.start()
    client = ControlClient(endpoints, timeout_s=5)
    try:
        assert ready.wait(30)
        wait_for(lambda: client.status().tick > 60, 30.0, "a second and more of ticks")
        status = client.status()
        assert status.measured_rate_hz <= 1 / 0.03 + 0.5
        text = slow_loop_text(status)
        assert text is not None and "below its 50 Hz" in text and "too busy" in text
        assert f"{status.measured_rate_hz:.1f} Hz" in text
        on_time = dataclasses.replace(status, measured_rate_hz=49.6)
        assert slow_loop_text(on_time) is None  # within 5 %: timer jitter
        assert slow_loop_text(dataclasses.replace(status, tick=10)) is None  # just started
    finally:
        process.request_stop()
        runner.join(timeout=30)
        client.close()
