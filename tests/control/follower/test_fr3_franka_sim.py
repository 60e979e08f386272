"""The FR3 adapter against franka-sim: an independent server speaking the real Franka
protocol to unmodified pylibfranka, with its motion-limit and communication checks on.

Nothing here stands in for franka-sim or pylibfranka. libfranka's port is fixed (1337),
so these tests take turns (a lock file, see ``franka_sim_server``). What franka-sim does
not do: it leaves ``tau_ext_hat_filtered`` at zero, so force feedback stays tested in
MuJoCo (test_teleop_contact.py); it tests connection, control, limits, faults, recovery.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pylibfranka")

from gelloforce.control.follower import fr3_realtime as rt
from gelloforce.control.follower.franka_common import FrankaConfig
from gelloforce.control.follower.pylibfranka_follower import PylibfrankaFollower

from .franka_sim_server import HOST, running_franka_sim

pytestmark = pytest.mark.slow

#: franka-sim's starting pose of the FR3.
SIM_Q0 = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
#: The engage offset of the issue: 0.78 rad on joints 2 and 4 (GELLO's tolerance is 0.8).
OFFSET = np.array([0.0, 0.78, 0.0, 0.78, 0.0, 0.0, 0.0])
#: State-age watchdog for these tests: franka-sim, a Python 1 kHz server sharing a loaded
#: machine, sometimes falls behind real time for tens of milliseconds (a real FR3 never
#: goes 50 ms, the adapter's default, without a state). A dead server is still seen at
#: once, through its closed connection.
STALE_AFTER_S = "0.5"
#: The robot process the reflex test runs (see its docstring).
PROVOKING_PROCESS = Path(__file__).with_name("provoking_realtime.py")


@pytest.fixture(scope="module")
def franka_sim(fsim_python, tmp_path_factory):
    with running_franka_sim(fsim_python, tmp_path_factory.mktemp("fsim")) as server:
        yield server


class ProvokingFollower(PylibfrankaFollower):
    """The FR3 adapter with the one thing only a test does: its robot process is
    ``provoking_realtime.py`` (the production loop plus a torque step on SIGUSR1), so
    that the fault path is exercised by a real reflex of the (simulated) robot."""

    def _robot_process_command(self, settings: rt.RealtimeSettings) -> list[str]:
        return [sys.executable, str(PROVOKING_PROCESS), settings.to_json()]

    def provoke_reflex(self) -> None:
        assert self._process is not None and self._process.poll() is None
        os.kill(self._process.pid, signal.SIGUSR1)


@pytest.fixture
def follower(franka_sim):
    f = ProvokingFollower(
        FrankaConfig(hostname=HOST, use_gripper=False),
        stale_after_s=float(STALE_AFTER_S),
    )
    f.connect()
    yield f
    f.disconnect()
    # Let the arm settle before the next test takes over (the server keeps its pose).
    time.sleep(0.2)


def _violations(server) -> list[str]:
    return [line for line in server.log().splitlines() if "motion limit violated" in line]


def _drive(follower, target: np.ndarray, seconds: float, rate_hz: float = 50.0) -> None:
    """Send ``target`` at the teleoperation loop's rate, as the loop would."""
    for _ in range(int(seconds * rate_hz)):
        follower.command(target, 0.0)
        time.sleep(1.0 / rate_hz)


def test_connect_and_hold_without_drift(follower, franka_sim):
    q0 = follower.state().q_rad
    samples = []
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        samples.append(follower.state().q_rad)
        time.sleep(0.02)
    drift = np.abs(np.asarray(samples) - q0).max()
    assert drift < 1e-3, f"drifted {drift * 1e3:.2f} mrad in 2 s"
    assert follower.fault is None and not _violations(franka_sim)


def test_moves_one_joint_by_0_2_rad_and_tracks_it(follower, franka_sim):
    q0 = follower.state().q_rad
    target = q0.copy()
    target[0] += 0.2
    _drive(follower, target, 2.0)
    q = follower.state().q_rad
    assert np.abs(q - target).max() < 1e-3
    assert follower.fault is None and not _violations(franka_sim)
    _drive(follower, q0, 1.5)


def test_a_0_78_rad_jump_on_joints_2_and_4_is_rate_limited_not_a_reflex(follower, franka_sim):
    # No ramp at all: the target jumps (at the FR3's velocity limits), and the 1 kHz loop's
    # set-point and torque limits alone keep every command inside the FCI's limits.
    q0 = follower.state().q_rad
    target = q0 + OFFSET
    setpoints = []
    for _ in range(150):
        follower.command(target, 0.0)
        setpoints.append(follower.setpoint())
        time.sleep(0.02)
    assert follower.fault is None, follower.fault
    assert not _violations(franka_sim)
    assert np.abs(follower.state().q_rad - target).max() < 1e-3
    from gelloforce.control.follower import fr3_limits

    t = np.array([s[0] for s in setpoints])
    q_d = np.array([s[1] for s in setpoints])
    tau = np.array([s[2] for s in setpoints])
    assert np.all(np.abs(tau) <= fr3_limits.TAU_MAX_NM)
    # the set-point's mean speed between samples (robot time) stays within its share
    dt = np.diff(t)[:, None]
    speed = (np.abs(np.diff(q_d, axis=0)) / np.where(dt > 0, dt, np.inf)).max(axis=0)
    assert np.all(speed <= fr3_limits.DQ_MAX_RAD_S * fr3_limits.SHARE["velocity"] + 1e-6)
    _drive(follower, q0, 3.0)


def test_a_provoked_reflex_is_a_fault_and_recover_makes_it_move_again(follower, franka_sim):
    q0 = follower.state().q_rad
    follower.provoke_reflex()  # one torque step of 5000 Nm/s, five times the limit
    deadline = time.monotonic() + 1.0
    while follower.fault is None and time.monotonic() < deadline:
        time.sleep(0.005)
    fault = follower.fault
    assert fault is not None and "127.0.0.1" in fault
    assert "controller_torque_discontinuity" in fault
    # faulted: no exception, the last reading, commands ignored
    assert follower.state().q_rad.shape == (7,)
    follower.command(q0 + 0.1, 0.0)
    follower.recover()
    assert follower.fault is None
    target = follower.state().q_rad.copy()
    target[0] += 0.1
    _drive(follower, target, 1.5)
    assert np.abs(follower.state().q_rad - target).max() < 1e-3
    assert follower.fault is None
    _drive(follower, q0, 1.5)


def test_the_panda_adapter_names_the_protocol_it_cannot_speak(franka_sim):
    """panda-python's libfranka 0.9.2 against franka-sim (libfranka >= 0.10's protocol).

    franka-sim cannot serve the Panda, so the Panda adapter stays tested without it; what
    a lab sees when it points the Panda adapter at an FR3 (or at franka-sim) is checked
    here, and that the refused client leaves the server serving the FR3.
    """
    pytest.importorskip("panda_py")
    from gelloforce.control.follower import make_follower
    from gelloforce.control.follower.base import FollowerUnreachableError

    panda = make_follower("panda", hostname=HOST, use_gripper=False)
    with pytest.raises(FollowerUnreachableError, match="another Franka protocol") as info:
        panda.connect()
    assert HOST in str(info.value) and "--follower fr3" in str(info.value)
    fr3 = PylibfrankaFollower(FrankaConfig(hostname=HOST, use_gripper=False))
    fr3.connect()
    assert np.isfinite(fr3.state().q_rad).all()
    fr3.disconnect()
