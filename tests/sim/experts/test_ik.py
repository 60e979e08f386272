"""Damped least-squares IK on the Pinocchio Panda (sim/experts/ik.py)."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.dynamics import PandaDynamics
from gelloforce.control.follower.panda_constants import HOME_Q_RAD, Q_MAX_RAD, Q_MIN_RAD
from gelloforce.sim.experts.ik import DlsIk, IkConfig


@pytest.fixture(scope="module")
def ik() -> DlsIk:
    return DlsIk(PandaDynamics(), config=IkConfig(max_iterations=200))


def test_reaches_poses_of_random_reachable_configurations(ik: DlsIk) -> None:
    rng = np.random.default_rng(0)
    home = np.asarray(HOME_Q_RAD)
    for _ in range(8):
        q_true = np.clip(home + rng.uniform(-0.5, 0.5, 7), Q_MIN_RAD + 0.1, Q_MAX_RAD - 0.1)
        result = ik.solve(ik.pose(q_true), home)
        assert result.converged(1e-3, 1e-2), (result.position_error_m, result.rotation_error_rad)
        reached = ik.pose(result.q_rad)
        np.testing.assert_allclose(reached[:3, 3], ik.pose(q_true)[:3, 3], atol=1e-3)


def test_solutions_stay_inside_the_joint_limits(ik: DlsIk) -> None:
    far = ik.pose(np.asarray(HOME_Q_RAD))
    far[:3, 3] += np.array([1.5, 0.0, 0.0])  # out of reach: best effort, never past a stop
    result = ik.solve(far, np.asarray(HOME_Q_RAD))
    margin = ik.config.limit_margin_rad
    assert np.all(result.q_rad >= Q_MIN_RAD + margin - 1e-12)
    assert np.all(result.q_rad <= Q_MAX_RAD - margin + 1e-12)
    assert result.position_error_m > 0.3


def test_warm_started_path_is_continuous(ik: DlsIk) -> None:
    """A target moving 2 mm per call gives joint steps of the same small size."""
    q = np.asarray(HOME_Q_RAD, dtype=float)
    start = ik.pose(q)
    for k in range(1, 50):
        target = start.copy()
        target[:3, 3] += np.array([0.002 * k, 0.001 * k, -0.001 * k])
        result = ik.solve(target, q)
        assert np.max(np.abs(result.q_rad - q)) < 0.05
        q = result.q_rad


def test_bad_config_and_frame_fail_clearly() -> None:
    with pytest.raises(ValueError, match="damping"):
        IkConfig(damping=0.0)
    with pytest.raises(ValueError, match="unknown frame"):
        DlsIk(PandaDynamics(), frame="no_such_frame")
