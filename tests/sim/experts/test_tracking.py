"""The hand-target integral correction (sim/experts/tracking.py)."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.follower.panda_constants import HOME_Q_RAD
from gelloforce.sim.experts.tracking import JointTracker, TrackingConfig


def test_integral_pushes_past_a_lagging_follower_and_is_clamped() -> None:
    tracker = JointTracker(TrackingConfig(integral_gain_per_s=5.0))
    plan = np.asarray(HOME_Q_RAD, dtype=float)
    follower = plan - 0.01  # lags by 10 mrad on every joint
    target = plan
    for _ in range(10):
        target = tracker.update(plan, follower, engaged=True, dt_s=0.02)
    assert np.all(target > plan)  # the hand leads the plan to make up the lag
    for _ in range(10_000):  # a blocked motion never winds up past the clamp
        target = tracker.update(plan, plan - 0.5, engaged=True, dt_s=0.02)
    np.testing.assert_allclose(target - plan, tracker.config.max_correction_rad)


def test_correction_bleeds_off_while_disengaged() -> None:
    tracker = JointTracker()
    plan = np.zeros(7)
    for _ in range(50):
        tracker.update(plan, plan - 0.05, engaged=True, dt_s=0.02)
    before = np.abs(tracker.correction_rad).max()
    tracker.update(plan, plan - 0.05, engaged=False, dt_s=0.02)
    assert np.abs(tracker.correction_rad).max() < before


def test_config_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="integral_gain"):
        TrackingConfig(integral_gain_per_s=-1.0)
    with pytest.raises(ValueError, match="7"):
        TrackingConfig(max_correction_rad=(0.1,) * 6)
