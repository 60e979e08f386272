"""Alignment refusal, ramp-in, bus watchdog and collision trip of the safety supervisor."""

import numpy as np
import pytest

from gelloforce.control.follower.panda_constants import Q_MAX_RAD
from gelloforce.control.safety import EngageRefused, SafetyConfig, SafetySupervisor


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
    assert np.all(s.clip_target(np.full(7, 10.0)) <= Q_MAX_RAD)
    assert s.check_contact(np.array([0, 0, 80.0, 0, 0, 0, 0]))
    assert "joint 3" in s.fault


def test_the_loop_holds_targets_to_its_followers_own_joint_range(rig):
    """The safety clip is the follower's range: an FR3 reaches joint 6 = 4.2 rad (its
    limit is 4.52), which the Panda's 3.75 used to cut short for every follower."""
    pytest.importorskip("pylibfranka")
    from gelloforce.control.follower import fr3_limits
    from gelloforce.control.follower.franka_common import FrankaConfig
    from gelloforce.control.follower.pylibfranka_follower import PylibfrankaFollower
    from gelloforce.control.loop import TeleopLoop

    target = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 4.2, 3.0])
    fr3 = PylibfrankaFollower(FrankaConfig(hostname="127.0.0.1"))  # built, not connected
    fr3_loop = TeleopLoop(rig.leader, fr3)
    np.testing.assert_array_equal(fr3_loop.safety.clip_target(target), target)
    np.testing.assert_array_equal(fr3_loop.safety.q_max_rad, fr3_limits.Q_MAX_RAD)
    # The simulated Panda states the Panda's range: the same target is held to it.
    panda_loop = TeleopLoop(rig.leader, rig.follower)
    clipped = panda_loop.safety.clip_target(target)
    assert clipped[5] == Q_MAX_RAD[5] < 4.2 and clipped[6] == Q_MAX_RAD[6] < 3.0


def test_a_follower_stating_a_wrong_shaped_range_is_refused(rig):
    from gelloforce.control.loop import TeleopLoop

    class OneJointShort:
        dof = 7
        joint_limits_rad = (np.zeros(6), np.ones(6))

        def __getattr__(self, name):
            return getattr(rig.follower, name)

    with pytest.raises(ValueError, match="invalid joint limits"):
        TeleopLoop(rig.leader, OneJointShort())


def test_the_bias_calibration_is_a_time_not_a_number_of_ticks():
    from gelloforce.control.loop import LoopConfig

    assert LoopConfig(rate_hz=50.0).bias_calibration_ticks == 25
    assert LoopConfig(rate_hz=500.0).bias_calibration_ticks == 250  # as long, not 50 ms
    with pytest.raises(ValueError, match="under 2 ticks at 2 Hz"):
        LoopConfig(rate_hz=2.0)
