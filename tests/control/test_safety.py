"""Alignment refusal, ramp-in, bus watchdog and collision trip of the safety supervisor."""

import numpy as np
import pytest

from gelloforce.control.safety import PANDA_Q_MAX_RAD, EngageRefused, SafetyConfig, SafetySupervisor


def test_misaligned_start_is_refused_naming_the_joint():
    s = SafetySupervisor(SafetyConfig(align_tolerance_rad=0.5))
    q_f = np.zeros(7)
    q_l = np.zeros(7)
    q_l[2] = 0.9
    with pytest.raises(EngageRefused, match="joint 3 off by 0.90 rad"):
        s.check_alignment(q_l, q_f)
    s.check_alignment(np.full(7, 0.4), q_f)


def test_ramp_goes_smoothly_from_follower_to_leader():
    s = SafetySupervisor(SafetyConfig(ramp_s=1.0))
    s.start_ramp(np.zeros(7))
    targets, gains = zip(*[s.ramp(np.ones(7), 0.1) for _ in range(12)], strict=True)
    assert gains[0] < 0.1 and gains[-1] == 1.0
    assert np.all(np.diff(gains) >= 0)
    assert np.allclose(targets[-1], 1.0)


def test_watchdog_trips_after_consecutive_failures_and_says_why():
    s = SafetySupervisor(SafetyConfig(max_consecutive_bus_failures=3))
    assert not s.bus_failed("timeout")
    s.bus_ok()
    assert not s.bus_failed("timeout")
    assert not s.bus_failed("timeout")
    assert s.bus_failed("servo 4: timeout")
    assert "stopped answering" in s.fault and "servo 4" in s.fault
    with pytest.raises(EngageRefused, match="faulted"):
        s.check_alignment(np.zeros(7), np.zeros(7))
    s.clear()
    s.check_alignment(np.zeros(7), np.zeros(7))


def test_estop_latches_and_limits_clip():
    s = SafetySupervisor(SafetyConfig())
    s.estop()
    with pytest.raises(EngageRefused, match="e-stop"):
        s.check_alignment(np.zeros(7), np.zeros(7))
    assert np.all(s.clip_target(np.full(7, 10.0)) <= PANDA_Q_MAX_RAD)
    assert s.check_contact(np.array([0, 0, 80.0, 0, 0, 0, 0]))
    assert "joint 3" in s.fault
