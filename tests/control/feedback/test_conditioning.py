"""Bias/deadband calibration, low-pass, saturation and rate limit of the feedback path."""

import numpy as np
import pytest

from gelloforce.control.feedback.conditioning import ConditioningConfig, TorqueConditioner


def _conditioner(**kw) -> TorqueConditioner:
    return TorqueConditioner(ConditioningConfig(**kw), saturation_nm=np.full(7, 0.4))


def test_free_motion_noise_falls_inside_the_deadband():
    rng = np.random.default_rng(0)
    bias = rng.normal(size=7)
    cond = _conditioner(lowpass_hz=0)
    cond.calibrate(bias + 0.3 * rng.normal(size=(200, 7)))
    fresh = bias + 0.3 * rng.normal(size=(500, 7))
    out = np.array([cond.condition_input(x, 0.02) for x in fresh])
    # 3 sigma: well over 99% of free-motion samples map to exactly zero.
    assert np.mean(out == 0.0) > 0.99


def test_contact_passes_the_deadband_continuously():
    cond = _conditioner(lowpass_hz=0, min_deadband_nm=0.5)
    cond.calibrate(np.zeros((10, 7)))
    out = cond.condition_input(np.full(7, 2.0), 0.02)
    assert np.allclose(out, 1.5)  # soft deadband: shifted, no jump at the edge
    assert np.allclose(cond.condition_input(np.full(7, 0.5), 0.02), 0.0)


def test_lowpass_converges_to_a_step():
    cond = _conditioner(lowpass_hz=5.0, min_deadband_nm=0.0)
    cond.calibrate(np.zeros((10, 7)))
    first = cond.condition_input(np.zeros(7), 0.002)
    assert np.allclose(first, 0)
    values = [cond.condition_input(np.ones(7), 0.002)[0] for _ in range(500)]
    assert 0 < values[0] < 0.1  # smoothed, not passed through
    assert values[-1] == pytest.approx(1.0, abs=1e-3)


def test_output_saturates_and_rate_limits():
    cond = _conditioner(rate_limit_nm_s=10.0)
    out1 = cond.shape_output(np.full(7, 5.0), np.zeros(7), 0.02)
    assert np.allclose(out1, 0.2)  # 10 Nm/s * 20 ms
    for _ in range(10):
        out = cond.shape_output(np.full(7, 5.0), np.zeros(7), 0.02)
    assert np.allclose(out, 0.4)  # saturation
    damped = _conditioner(rate_limit_nm_s=0, leader_damping_nms=0.1).shape_output(
        np.zeros(7), np.full(7, 1.0), 0.02
    )
    assert np.allclose(damped, -0.1)


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError):
        ConditioningConfig(lowpass_hz=-1)
    with pytest.raises(ValueError):
        _conditioner().calibrate(np.zeros((1, 7)))
