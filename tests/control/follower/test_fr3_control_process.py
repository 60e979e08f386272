"""`gelloforce control --follower fr3 --robot 127.0.0.1` against franka-sim, with the
virtual GELLO on a pty: engage from an offset, a stalled robot process, a vanished robot.

Its own module (not test_fr3_franka_sim.py): that module's server holds libfranka's
fixed port for the module's lifetime, and this test needs a server of its own to kill.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pylibfranka")

from gelloforce.control.realtime_setup import fifo_allowed
from tests.control.conftest import free_port
from tests.sim.virtual_gello_cli import initial_q_arg, running_virtual_gello
from tests.waiting import wait_for

from .franka_sim_server import HOST, running_franka_sim
from .test_fr3_franka_sim import OFFSET, SIM_Q0, STALE_AFTER_S, _violations

pytestmark = pytest.mark.slow


def _child_pid(control_pid: int, module: bytes) -> int:
    children = Path(f"/proc/{control_pid}/task/{control_pid}/children").read_text().split()
    for pid in children:
        if module in Path(f"/proc/{pid}/cmdline").read_bytes():
            return int(pid)
    raise AssertionError(f"no {module.decode()} process among {children}")


def _err(sample) -> float:
    """The largest joint tracking error of a telemetry sample (inf for no sample)."""
    if sample is None:
        return float("inf")
    return float(np.abs(np.asarray(sample.q_follower) - np.asarray(sample.q_leader)).max())


def _ramp_done(sample):
    """The sample once the loop's target is the leader's pose (the engage ramp is over)."""
    if sample is None or not sample.engaged:
        return None
    done = np.allclose(sample.q_target, sample.q_leader, atol=1e-6)
    return sample if done else None


def _settled(sample):
    """The sample once the follower tracks the leader within 0.01 rad on every joint."""
    return sample if sample is not None and sample.engaged and _err(sample) < 0.01 else None


def _robot_process_pid(control_pid: int) -> int:
    return _child_pid(control_pid, b"gelloforce.control.follower.fr3_realtime")


def test_gelloforce_control_on_franka_sim_engages_faults_recovers_and_survives(
    fsim_python, tmp_path
):
    from gelloforce.control.calibration import GelloCalibration
    from gelloforce.control.ipc import ControlClient, ControlEndpoints, TelemetrySubscriber

    calibration = GelloCalibration().save(tmp_path / "gello.toml")
    leader_q = SIM_Q0 + OFFSET
    with running_virtual_gello("--initial-q", initial_q_arg([*leader_q, 0])) as port:
        control = None
        try:
            with running_franka_sim(fsim_python, tmp_path) as server:
                ep = ControlEndpoints(
                    f"tcp://127.0.0.1:{free_port()}",
                    f"tcp://127.0.0.1:{free_port()}",
                    keys_dir=str(tmp_path / "data" / "control_keys"),
                )
                control = subprocess.Popen(
                    [
                        sys.executable, "-m", "gelloforce.app.cli", "control",
                        "--leader-port", port, "--calibration", str(calibration),
                        "--follower", "fr3", "--robot", HOST,
                        "--command", ep.command, "--telemetry", ep.telemetry,
                        "--data-dir", str(tmp_path / "data"),
                        # The GELLO's bus in a process of its own (auto picks it above
                        # 100 Hz); test_browser_recover.py runs the 50 Hz default (tick).
                        "--leader-bus", "process",
                        # franka-sim is a Python 1 kHz server that stalls on a loaded
                        # machine, where a real FR3 never does.
                        "--robot-timeout-s", STALE_AFTER_S,
                    ],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                    env={**os.environ, "MUJOCO_GL": "egl"},
                )  # fmt: skip
                line = control.stdout.readline()
                assert line.startswith("control ready"), line + control.stdout.read()
                client = ControlClient(ep, timeout_s=5.0)
                wait_for(lambda: client.status().bias_calibrated, 10.0, "bias calibration")

                # 1. engage from 0.78 rad off on joints 2 and 4: the ramp completes (the
                #    target the loop sends reaches the leader), the follower then settles on
                #    it, no reflex. Waited for, not slept: franka-sim, a Python 1 kHz server,
                #    runs slower than real time on a slower or loaded machine.
                assert client.engage().engaged is True
                with TelemetrySubscriber(ep.telemetry) as sub:  # every sample, in order
                    wait_for(lambda: _ramp_done(sub.recv(0.5)), 10.0, "ramp's end", poll_s=0)
                    wait_for(lambda: _settled(sub.recv(0.5)), 15.0, "error < 0.01", poll_s=0)
                status = client.status()
                assert status.engaged and status.fault is None, status
                # A real rig gets the real-time set-up (auto): the loop and the bus process
                # under SCHED_FIFO where this machine allows it, and it says which.
                bus_pid = _child_pid(control.pid, b"gelloforce.control.leader_process")
                if fifo_allowed():
                    assert status.realtime.startswith("SCHED_FIFO 60"), status.realtime
                    policy = os.sched_getscheduler(bus_pid) & ~os.SCHED_RESET_ON_FORK
                    assert policy == os.SCHED_FIFO
                    assert "bus process SCHED_FIFO 55" in status.realtime, status.realtime
                else:
                    assert "refused" in status.realtime, status.realtime
                assert status.bus["process"] and status.bus["transactions"] > 0
                assert not _violations(server)

                # 2. the robot process stalls (as a stuck computer would): a fault, not a crash;
                #    recover then engage works in the same control process
                robot_pid = _robot_process_pid(control.pid)
                os.kill(robot_pid, signal.SIGSTOP)
                time.sleep(0.8)
                os.kill(robot_pid, signal.SIGCONT)
                status = wait_for(lambda: (s := client.status()).fault and s, 2.0, "the fault")
                assert status and not status.engaged, status
                assert "127.0.0.1" in status.fault and "stopped answering" in status.fault
                with pytest.raises(Exception, match="faulted"):
                    client.engage()
                assert client.recover().fault is None
                assert client.engage().engaged is True
                time.sleep(1.5)
                status = client.status()
                assert status.engaged and status.fault is None, status

                # 3. the robot vanishes while engaged: fault naming it within 100 ms, leader
                #    goal currents zero, the control process still answering
                with TelemetrySubscriber(ep.telemetry) as sub:
                    assert wait_for(lambda: sub.recv(0.5), 2.0, "telemetry").engaged
                    server.kill()
                    t_kill = time.monotonic()
                    faulted = None
                    while faulted is None and time.monotonic() - t_kill < 2.0:
                        msg = sub.recv(0.1)
                        if msg is not None and msg.fault:
                            faulted, t_seen = msg, time.monotonic()
                assert faulted is not None, "no fault within 2 s of the server's death"
                assert "127.0.0.1" in faulted.fault
                assert t_seen - t_kill < 0.1, f"fault seen {1e3 * (t_seen - t_kill):.0f} ms after"
                assert not faulted.engaged and not np.any(faulted.tau_leader)
                status = client.status()
                assert status.fault and not status.engaged
                assert control.poll() is None
                with pytest.raises(Exception, match="127.0.0.1"):
                    client.recover()  # nothing listens any more: a clear refusal, still up
                assert client.status().fault
                client.shutdown()
                assert control.wait(timeout=15) == 0
        finally:
            if control is not None and control.poll() is None:
                control.kill()
                control.wait()
