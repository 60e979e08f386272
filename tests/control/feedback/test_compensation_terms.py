"""The compensation terms one by one: what each adds, and what it must never do."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.feedback.compensation import (
    CompensationConfig,
    LeaderCompensation,
    sampled_gain_limits,
)
from gelloforce.control.feedback.compensation_terms import (
    JointLimitBarrier,
    NullSpaceTerm,
    StaticFrictionTerm,
)
from gelloforce.control.leader_model import LeaderModel

HOME = np.array(PANDA_HOME_RAD)


@pytest.fixture(scope="module")
def model() -> LeaderModel:
    return LeaderModel()


def test_gravity_term_is_the_model_gravity_scaled(model):
    comp = LeaderCompensation(
        CompensationConfig(gravity_scale=0.5, friction_scale=0, limit_scale=0), model
    )
    assert set(comp.terms) == {"gravity"}
    assert np.allclose(comp.torque_nm(HOME, np.zeros(7)), 0.5 * model.gravity(HOME))


def test_friction_dither_stays_below_breakaway_and_averages_to_zero():
    fs, fc = np.full(7, 0.02), np.full(7, 0.012)
    term = StaticFrictionTerm(fs, fc, scale=0.8)
    at_rest = np.array([term.torque_nm(HOME, np.zeros(7)) for _ in range(10)])
    assert np.all(np.abs(at_rest) < fs)  # never moves a joint by itself
    assert np.allclose(at_rest.sum(axis=0), 0.0)  # a dither, not a push
    assert np.allclose(np.abs(at_rest), 0.016)
    with pytest.raises(ValueError, match="below breakaway"):
        StaticFrictionTerm(fs, fc, scale=1.0)


def test_friction_term_follows_motion_and_holds_over_the_command_delay():
    fs, fc = np.full(7, 0.02), np.full(7, 0.012)
    term = StaticFrictionTerm(fs, fc, scale=0.8, hold_ticks=2)
    moving = np.full(7, 0.2)
    tau = term.torque_nm(HOME, moving)
    assert np.all(tau > 0) and np.all(tau < fs)
    assert np.allclose(tau, 0.8 * term.sliding_friction_nm(moving))
    # The next two readings are still (the joint stopped on the other dither half), but
    # the sliding compensation holds in the direction of motion...
    for _ in range(2):
        assert np.all(term.torque_nm(HOME, np.zeros(7)) > 0)
    # ...and then the dither resumes.
    signs = {np.sign(term.torque_nm(HOME, np.zeros(7))[0]) for _ in range(2)}
    assert signs == {-1.0, 1.0}


def test_null_space_torque_exerts_no_force_at_the_handle(model):
    term = NullSpaceTerm(model, HOME, stiffness_nm_per_rad=0.1, damping=1e-4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = HOME + rng.uniform(-0.5, 0.5, 7)
        tau = term.torque_nm(q, np.zeros(7))
        jac = model.handle_jacobian(q)
        # (J J^T)^-1 J tau: the handle wrench that would explain tau; none.
        wrench = np.linalg.solve(jac @ jac.T, jac @ tau)
        assert np.linalg.norm(wrench) < 1e-3 * max(np.linalg.norm(tau), 1e-9) + 1e-9
        assert np.linalg.norm(tau) > 1e-4  # yet it does push the elbow


def test_barrier_is_zero_off_the_band_continuous_and_pushes_inward(model):
    lo, hi = model.lower_limit_rad, model.upper_limit_rad
    barrier = JointLimitBarrier(lo, hi, margin_rad=0.2, stiffness_nm_per_rad=2.0)
    assert np.all(barrier.torque_nm(HOME, np.zeros(7)) == 0)
    edge = lo + 0.2
    assert np.allclose(barrier.torque_nm(edge, np.zeros(7)), 0.0)
    assert np.all(barrier.torque_nm(lo + 0.1, np.zeros(7)) > 0)
    assert np.all(barrier.torque_nm(hi - 0.1, np.zeros(7)) < 0)
    assert np.allclose(barrier.torque_nm(hi, np.zeros(7)), -0.4)
    # damping only on the way in
    into = barrier.torque_nm(hi - 0.1, np.full(7, 1.0))
    out = barrier.torque_nm(hi - 0.1, np.full(7, -1.0))
    assert np.all(into < out)
    assert np.allclose(out, barrier.torque_nm(hi - 0.1, np.zeros(7)))


def test_barrier_gains_are_capped_by_the_tick(model):
    k50, b50 = sampled_gain_limits(model, 1 / 50)
    k500, _ = sampled_gain_limits(model, 1 / 500)
    assert np.allclose(k500, 100 * k50)
    comp = LeaderCompensation(CompensationConfig(), model, period_s=1 / 50)
    barrier = comp.terms["limits"]
    assert np.all(barrier.stiffness_nm_per_rad <= k50 + 1e-12)
    assert np.all(barrier.damping_nms_per_rad <= b50 + 1e-12)
    assert barrier.stiffness_nm_per_rad[6] < 1.0  # the light wrist: soft at 50 Hz


def test_total_is_clipped_to_the_shared_saturation(model):
    comp = LeaderCompensation(CompensationConfig(friction_scale=0, limit_scale=0), model)
    saturation = np.full(7, 0.1)
    tau = comp.add_to(np.full(7, 0.05), HOME, np.zeros(7), saturation)
    assert np.all(np.abs(tau) <= saturation)
    assert np.allclose(tau, np.clip(0.05 + model.gravity(HOME), -0.1, 0.1))


def test_config_validation():
    with pytest.raises(ValueError):
        CompensationConfig(friction_scale=1.2)
    with pytest.raises(ValueError):
        CompensationConfig(gravity_scale=-1)
    with pytest.raises(ValueError):
        CompensationConfig(static_friction_nm=(0.02,) * 6)
