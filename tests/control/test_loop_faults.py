"""Faults: a silent bus holds the follower and zeroes the leader; misalignment is refused."""

import numpy as np
import pytest

from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.safety import EngageRefused

from .conftest import HOME, make_loop, press_target


def _engaged_loop(rig, **config):
    loop = make_loop(rig, **config)
    for _ in range(25):
        loop.tick()
    loop.engage()
    for _ in range(60):
        loop.tick()
    return loop


def test_silent_bus_holds_follower_zeroes_leader_and_says_why(rig):
    loop = _engaged_loop(rig, controller="fp")
    rig.set_hand_target(press_target(rig), 0.0)  # push, so the leader carries current
    for _ in range(50):
        sample = loop.tick()
    assert np.any(sample.tau_leader != 0)
    q_before = sample.q_follower.copy()
    rig.gello.silence(4)  # servo 4 stops answering mid-session
    rig.set_hand_target(HOME + 0.3, 0.0)  # the hand keeps moving; the follower must not
    samples = [loop.tick() for _ in range(40)]
    last = samples[-1]
    assert not last.engaged
    assert "stopped answering" in last.fault and "servo 4" in last.fault
    assert np.all(last.tau_leader == 0)
    # Leader current is commanded to zero on every servo that can still hear us...
    for servo_id in (1, 2, 3, 5, 6, 7, 8):
        assert rig.gello.servo(servo_id).get(Reg.GOAL_CURRENT) == 0
    # ...and the follower holds where it was instead of chasing a stale target.
    assert np.allclose(last.q_follower, q_before, atol=0.05)
    assert "stopped answering" in loop.safety.fault
    with pytest.raises(EngageRefused, match="faulted"):
        loop.engage()
    rig.gello.unsilence(4)


def test_misaligned_start_is_refused_with_the_joint_named(rig):
    loop = make_loop(rig, controller="fp")
    q = HOME.copy()
    q[0] += 1.2
    rig.set_hand_target(q, 0.0)
    for _ in range(75):
        loop.tick()
    with pytest.raises(EngageRefused, match="joint 1 off by"):
        loop.engage()
    assert not loop.engaged


def test_estop_latches_until_cleared(rig):
    loop = _engaged_loop(rig, controller="fp")
    loop.estop()
    sample = loop.tick()
    assert sample.estop and not sample.engaged
    with pytest.raises(EngageRefused, match="e-stop"):
        loop.engage()
    loop.clear_estop()
    loop.engage()
    assert loop.engaged


def test_commands_from_another_thread_apply_between_ticks(rig):
    import threading

    loop = make_loop(rig, controller="fp")
    result = {}

    def worker():
        result["value"] = loop.submit(lambda: loop.set_controller("none") or loop.controller)
        try:
            loop.submit(lambda: loop.set_controller("bogus"))
        except ValueError as exc:
            result["error"] = str(exc)

    thread = threading.Thread(target=worker)
    thread.start()
    while thread.is_alive():
        loop.tick()
    assert result["value"] == "none"
    assert "unknown feedback law" in result["error"]
    assert loop.controller == "none"  # a refused command changes nothing
