"""Follower registry and the real-robot adapters' configuration and failure messages."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from gelloforce.control.follower import (
    FOLLOWERS,
    FollowerError,
    FollowerNotInstalledError,
    FollowerUnreachableError,
    make_follower,
)
from gelloforce.control.follower.franka_common import FrankaConfig, TargetClipper
from gelloforce.control.follower.panda_constants import DQ_MAX_RAD_S, HOME_Q_RAD, Q_MIN_RAD

REAL = [("panda", "panda_py", "gelloforce[panda]"), ("fr3", "pylibfranka", "gelloforce[fr3]")]
#: Loopback with nothing listening on the FCI port: refused at once, and no traffic ever
#: leaves the machine (tests must never reach a real network address).
UNREACHABLE = "127.0.0.1"


def test_registry_names_every_follower():
    assert set(FOLLOWERS) == {"panda", "fr3"}  # the simulated one is built by sim.rig


def test_unknown_kind_lists_the_choices():
    with pytest.raises(ValueError, match="unknown follower 'ur5'.*fr3, panda"):
        make_follower("ur5")


@pytest.mark.parametrize(("kind", "module", "extra"), REAL)
def test_missing_package_names_the_install_extra(kind, module, extra, monkeypatch):
    # A None entry in sys.modules makes `import module` fail exactly as when the package
    # is not installed, whether or not this machine has it.
    monkeypatch.setitem(sys.modules, module, None)
    follower = make_follower(kind, hostname="172.16.0.2")
    with pytest.raises(
        FollowerNotInstalledError, match=rf"pip install '{extra}'".replace("[", r"\[")
    ):
        follower.connect()


@pytest.mark.parametrize(("kind", "module", "extra"), REAL)
@pytest.mark.timeout(120)
def test_unreachable_robot_names_the_address(kind, module, extra):
    follower = make_follower(kind, hostname=UNREACHABLE)
    with pytest.raises(FollowerUnreachableError, match=UNREACHABLE):
        follower.connect()


@pytest.mark.parametrize("kind", ["panda", "fr3"])
def test_commands_before_connect_are_refused(kind):
    follower = make_follower(kind)
    with pytest.raises(FollowerError, match="not connected"):
        follower.command(HOME_Q_RAD, 0.0)
    with pytest.raises(FollowerError, match="not connected"):
        follower.state()
    follower.disconnect()  # harmless when never connected


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hostname": ""}, "hostname"),
        ({"hostname": "robot arm"}, "hostname"),
        ({"hostname": "http://172.16.0.2"}, "hostname"),
        ({"stiffness_nm_rad": (600.0,) * 6}, "stiffness_nm_rad"),
        ({"damping_nms_rad": (-1.0,) * 7}, "damping_nms_rad"),
        ({"max_speed_rad_s": (0.0,) * 7}, "max_speed_rad_s"),
        ({"max_speed_rad_s": (1.0,) * 6}, "max_speed_rad_s"),
        ({"gripper_force_n": 100.0}, "70 N"),
        ({"gripper_close_threshold": 1.0}, "gripper_close_threshold"),
        ({"gripper_hysteresis": 0.6}, "gripper_hysteresis"),
    ],
)
def test_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FrankaConfig(**kwargs)


@pytest.mark.parametrize("hostname", ["172.16.0.2", "fe80::1", "panda.local", "fr3-lab"])
def test_valid_hostnames(hostname):
    assert FrankaConfig(hostname=hostname).hostname == hostname


def test_unknown_setting_is_a_type_error():
    with pytest.raises(TypeError):
        make_follower("panda", host="172.16.0.2")


def test_target_clipper_limits_speed_and_joint_range():
    """The simulated arm's rule on the real adapters: a speed, timed by the clock."""
    now = [0.0]
    clipper = TargetClipper(
        FrankaConfig(max_speed_rad_s=(5.0,) * 7), HOME_Q_RAD, clock=lambda: now[0]
    )
    # The first command: one 50 Hz tick's worth (5 rad/s x 20 ms).
    np.testing.assert_allclose(clipper.clip(HOME_Q_RAD + 1.0), HOME_Q_RAD + 0.1)
    now[0] += 0.002  # a 500 Hz tick later: 10 mrad more, not another 0.1
    np.testing.assert_allclose(clipper.clip(HOME_Q_RAD + 1.0), HOME_Q_RAD + 0.11)
    for _ in range(200):
        now[0] += 0.02
        q = clipper.clip(np.full(7, -10.0))
    np.testing.assert_allclose(q, Q_MIN_RAD + 0.01)
    default = TargetClipper(FrankaConfig(), HOME_Q_RAD, clock=lambda: now[0])
    np.testing.assert_allclose(default.max_speed_rad_s, DQ_MAX_RAD_S)  # the Panda's own
    with pytest.raises(ValueError, match="finite"):
        clipper.clip(np.full(7, np.inf))
