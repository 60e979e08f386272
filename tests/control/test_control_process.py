"""`gelloforce control --sim` as a real process: commands, telemetry, recording, SIGTERM."""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass
from typing import ClassVar

import pytest

from gelloforce.control.ipc import (
    ControlClient,
    ControlEndpoints,
    ControlError,
    TelemetrySubscriber,
)
from gelloforce.control.messages import Command
from tests.waiting import wait_for

from .conftest import free_port, spawn_control


@dataclass(frozen=True)
class _SelfDestruct(Command):
    """A command this version of the control process has never heard of."""

    command: ClassVar[str] = "self_destruct"


@pytest.fixture
def control_process(tmp_path):
    proc, ep = spawn_control("--data-dir", str(tmp_path))
    yield proc, ep
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_commands_telemetry_recording_and_clean_exit(control_process, tmp_path):
    proc, ep = control_process
    client = ControlClient(ep, timeout_s=3.0)
    status = client.status()
    assert status.sim and status.controller == "fp" and not status.engaged
    assert not status.can_recover  # the simulated Panda never faults

    with TelemetrySubscriber(ep.telemetry) as sub:
        samples = []
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and len(samples) < 60:
            sample = sub.recv(0.5)
            if sample is not None:
                samples.append(sample)
    assert len(samples) >= 40
    ticks = [s.tick for s in samples]
    span_s = samples[-1].t_s - samples[0].t_s
    # One sample per tick, paced by the 50 Hz clock: consecutive ticks, never faster than
    # 20 ms apart. A loaded machine may run late ticks (slower), which is its clock's
    # business (test_clock.py), not a wrong behaviour; a clock that did not pace at all
    # would run hundreds of ticks a second.
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
    assert 20.0 < (ticks[-1] - ticks[0]) / span_s <= 50.0 * 1.05
    assert len(samples[-1].q_follower) == 7 and len(samples[-1].leader_goal_current_ma) == 8

    wait_for(lambda: client.status().bias_calibrated, 10.0, "start-up bias calibration")
    assert client.engage().engaged is True
    assert client.set_kf(0.02).k_f == 0.02
    with pytest.raises(ControlError, match="outside the range the rig allows"):
        client.set_kf(3.0)
    with pytest.raises(ControlError, match="unknown feedback law"):
        client.set_controller("magic")
    assert client.set_controller("fp_jacobian").controller == "fp_jacobian"
    assert client.status().compensation is False  # off unless asked for (issue 17)
    assert client.set_compensation(True).compensation is True
    assert client.status().compensation is True
    assert client.set_compensation(False).compensation is False
    with pytest.raises(ControlError, match="unknown command"):
        client.request(_SelfDestruct())
    path = client.start_episode(str(tmp_path / "eps"), {"operator": "test"}).path
    wait_for(lambda: client.status().episode_steps >= 15, 10.0, "15 recorded ticks")
    stopped = client.stop_episode(False)
    assert stopped.path == path and stopped.steps >= 15
    assert client.estop().estop is True
    assert client.status().estop is True
    with pytest.raises(ControlError, match="has no faults to recover from"):
        client.recover()

    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert "control stopped" in proc.stdout.read()

    from gelloforce.episode import load_episode

    episode = load_episode(path, load_images=False)
    assert episode.metadata["task"] == "nut_assembly"


def test_compensation_from_the_command_line_and_in_the_episode(tmp_path):
    """`--compensation --leader-gravity` (issue 17): on from the start, switchable, and each
    episode's metadata says whether it was on (what the loop ran, not what was asked)."""
    from gelloforce.episode import load_episode

    proc, ep = spawn_control("--data-dir", str(tmp_path), "--compensation", "--leader-gravity")
    try:
        client = ControlClient(ep, timeout_s=3.0)
        assert client.status().compensation is True
        path = client.start_episode(str(tmp_path / "eps"), {"compensation": False}).path
        time.sleep(0.3)
        client.stop_episode(False)
        assert client.set_compensation(False).compensation is False
        assert client.status().compensation is False
        client.shutdown()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert load_episode(path).metadata["compensation"] is True


def test_a_dead_control_process_times_out_cleanly():
    ep = ControlEndpoints(f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}")
    client = ControlClient(ep, timeout_s=0.2)
    from gelloforce.control.ipc import ControlTimeout

    with pytest.raises(ControlTimeout, match="did not answer"):
        client.status()
    with pytest.raises(ControlTimeout):  # the REQ socket was rebuilt: a second try works
        client.status()
