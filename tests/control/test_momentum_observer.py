"""Momentum observer on the Pinocchio Panda alone: recovers known external torques."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gelloforce.control.dynamics import PandaDynamics
from gelloforce.control.follower.panda_constants import (
    DAMPING_NMS_RAD,
    HOME_Q_RAD,
    STIFFNESS_NM_RAD,
)
from gelloforce.control.momentum_observer import MomentumObserver, MomentumObserverConfig

DT_S = 0.001


@pytest.fixture(scope="module")
def dynamics() -> PandaDynamics:
    return PandaDynamics()


def simulate(dynamics, tau_env_fn, seconds, gain_per_s=50.0, q_wiggle_rad=0.0, dt_s=DT_S):
    """Pinocchio forward dynamics (semi-implicit Euler) under joint impedance + gravity,
    with ``tau_env_fn(t)`` applied to the joints; returns times, estimates, tau_env."""
    model, data = dynamics.model, dynamics.model.createData()
    observer = MomentumObserver(dynamics, MomentumObserverConfig(gain_per_s=gain_per_s, dt_s=dt_s))
    q, dq = HOME_Q_RAD.copy(), np.zeros(7)
    times, estimates, truths = [], [], []
    for k in range(int(round(seconds / dt_s))):
        t = k * dt_s
        q_d = HOME_Q_RAD + q_wiggle_rad * np.sin(2 * np.pi * 0.7 * t + np.arange(7))
        tau = STIFFNESS_NM_RAD * (q_d - q) - DAMPING_NMS_RAD * dq + dynamics.gravity(q)
        estimates.append(observer.update(q, dq, tau))
        tau_env = tau_env_fn(t)
        truths.append(tau_env)
        times.append(t)
        ddq = pin.aba(model, data, q, dq, tau + tau_env)
        dq = dq + dt_s * ddq
        q = q + dt_s * dq
    return np.array(times), np.array(estimates), np.array(truths)


def test_recovers_constant_applied_torque_with_franka_sign(dynamics):
    tau_env = np.array([2.0, -5.0, 1.5, 4.0, -1.0, 0.8, 0.3])
    times, est, _ = simulate(dynamics, lambda t: tau_env if t >= 0.1 else np.zeros(7), 0.6)
    # Franka convention: the robot pushes back on whatever pushes it.
    np.testing.assert_allclose(est[-1], -tau_env, atol=0.02)
    assert np.abs(est[times < 0.1]).max() < 1e-6


def test_first_order_response_with_time_constant_one_over_gain(dynamics):
    gain = 40.0
    tau_env = np.full(7, 3.0)
    times, est, _ = simulate(dynamics, lambda t: tau_env, 0.2, gain_per_s=gain)
    at_tau = np.argmin(np.abs(times - 1.0 / gain))
    # After one time constant a first-order filter reaches 1 - 1/e of the step.
    np.testing.assert_allclose(-est[at_tau], tau_env * (1 - np.exp(-1)), rtol=0.05)


def test_free_motion_leaves_only_first_order_discretisation_error(dynamics):
    errors = []
    for dt_s in (DT_S, DT_S / 2):
        _, est, _ = simulate(dynamics, lambda t: np.zeros(7), 1.5, q_wiggle_rad=0.3, dt_s=dt_s)
        errors.append(np.abs(est).max())
    # With an exact model only the Euler discretisation remains (C^T dq is right): it is
    # small at 1 kHz and halves with the step.
    assert errors[0] < 0.15
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.15)


def test_tracks_time_varying_torque(dynamics):
    def tau_env(t):
        return np.array([3, -4, 2, 5, -1, 1, 0.5]) * np.sin(2 * np.pi * 1.0 * t)

    times, est, truth = simulate(dynamics, tau_env, 2.0, gain_per_s=100.0, q_wiggle_rad=0.2)
    for j in range(7):
        assert np.corrcoef(-est[:, j], truth[:, j])[0, 1] > 0.99


def test_reset_restarts_at_zero(dynamics):
    observer = MomentumObserver(dynamics)
    q, dq = HOME_Q_RAD, np.full(7, 0.1)
    tau = dynamics.gravity(q) + 5.0
    for _ in range(50):
        last = observer.update(q, dq, tau)
    assert np.abs(last).max() > 1.0
    observer.reset()
    assert observer.tau_env_nm is None
    np.testing.assert_array_equal(observer.update(q, dq, tau), np.zeros(7))


@pytest.mark.parametrize(
    "kwargs",
    [{"gain_per_s": 0.0}, {"gain_per_s": -5.0}, {"gain_per_s": 2000.0}, {"dt_s": 0.0}],
)
def test_config_rejects_unstable_or_invalid_settings(kwargs):
    with pytest.raises(ValueError):
        MomentumObserverConfig(**kwargs)


class _ThreeMethodModel:
    """A RigidBodyModel with only the protocol's three methods (no momentum_terms)."""

    def __init__(self, dynamics: PandaDynamics) -> None:
        self._dynamics = dynamics

    def mass_matrix(self, q_rad):
        return self._dynamics.mass_matrix(q_rad)

    def coriolis(self, q_rad, dq_rad_s):
        return self._dynamics.coriolis(q_rad, dq_rad_s)

    def gravity(self, q_rad):
        return self._dynamics.gravity(q_rad)


def test_precomputed_terms_and_three_method_models_give_the_same_estimate(dynamics):
    rng = np.random.default_rng(4)
    observers = [MomentumObserver(dynamics), MomentumObserver(_ThreeMethodModel(dynamics))]
    with_terms = MomentumObserver(dynamics)
    for _ in range(50):
        q = HOME_Q_RAD + 0.3 * rng.standard_normal(7)
        dq, tau = rng.standard_normal(7), rng.standard_normal(7)
        estimates = [observer.update(q, dq, tau) for observer in observers]
        estimates.append(with_terms.update(q, dq, tau, with_terms.terms(q, dq)))
        for estimate in estimates[1:]:
            np.testing.assert_array_equal(estimate, estimates[0])
        np.testing.assert_array_equal(with_terms.tau_ext_nm, estimates[0])
