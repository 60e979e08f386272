"""Feedback laws: eq. 2 and its Jacobian-mapped variant, checked as properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gelloforce.control.feedback import (
    ForcePositionFeedback,
    JacobianForcePositionFeedback,
    LawInputs,
    NoFeedback,
    law_names,
    law_spec,
)
from gelloforce.control.feedback.laws import damped_pinv_transpose

floats = st.floats(-20, 20, allow_nan=False)


def test_registry_names_and_unknown_law():
    assert law_names() == ("none", "fp", "fp_jacobian")
    with pytest.raises(ValueError, match="choose one of none, fp, fp_jacobian"):
        law_spec("bilateral")
    with pytest.raises(ValueError, match="fp_jacobian needs follower and leader Jacobians"):
        law_spec("fp_jacobian").make(LawInputs(k_f=0.01))
    assert law_spec("fp").make(LawInputs(k_f=0.01)).k_f == 0.01
    assert not law_spec("none").has_gain


def test_none_gives_no_torque():
    tau = NoFeedback().leader_torque(np.arange(7.0), np.zeros(7), np.zeros(7))
    assert np.array_equal(tau, np.zeros(7))


@given(st.lists(floats, min_size=7, max_size=7), st.floats(0, 0.3))
def test_fp_is_minus_kf_tau_ext(tau_ext, k_f):
    tau = ForcePositionFeedback(k_f=k_f).leader_torque(np.array(tau_ext), np.zeros(7), np.zeros(7))
    assert np.allclose(tau, -k_f * np.array(tau_ext))


def test_fp_rejects_negative_gain():
    with pytest.raises(ValueError):
        ForcePositionFeedback(k_f=-0.1)


def _random_jacobian(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(6, 7))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.lists(floats, min_size=6, max_size=6))
def test_wrench_recovered_from_tau_ext(seed, wrench):
    jac = _random_jacobian(seed)
    law = JacobianForcePositionFeedback(lambda q: jac, lambda q: jac, k_f=0.1, damping=1e-6)
    tau_ext = jac.T @ np.array(wrench)
    assert np.allclose(law.wrench(tau_ext, np.zeros(7)), wrench, atol=1e-5)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.lists(floats, min_size=6, max_size=6), st.floats(0.3, 1.0))
def test_jacobian_law_scales_force_and_keeps_moment(seed, wrench, scale):
    jac = _random_jacobian(seed)
    leader_jac = np.vstack([scale * jac[:3], jac[3:]])  # a scaled copy of the follower
    law = JacobianForcePositionFeedback(
        lambda q: jac, lambda q: leader_jac, k_f=0.1, length_scale=scale, damping=1e-6
    )
    f, m = np.array(wrench[:3]), np.array(wrench[3:])
    tau_l = law.leader_torque(jac.T @ np.array(wrench), np.zeros(7), np.zeros(7))
    expected = -0.1 * (scale**2 * jac[:3].T @ f + jac[3:].T @ m)
    assert np.allclose(tau_l, expected, atol=1e-4)


def test_jacobian_law_equals_fp_for_same_size_arms():
    jac = _random_jacobian(3)
    tau_ext = jac.T @ np.array([5.0, -2.0, 1.0, 0.2, 0.1, -0.3])
    law = JacobianForcePositionFeedback(lambda q: jac, lambda q: jac, k_f=0.07, damping=1e-7)
    fp = ForcePositionFeedback(k_f=0.07)
    assert np.allclose(
        law.leader_torque(tau_ext, np.zeros(7), np.zeros(7)),
        fp.leader_torque(tau_ext, np.zeros(7), np.zeros(7)),
        atol=1e-5,
    )


def test_damped_pinv_stays_bounded_at_a_singularity():
    jac = np.zeros((6, 7))
    jac[0, 0] = 1.0  # rank one: five wrench directions unobservable
    wrench = damped_pinv_transpose(jac, np.full(7, 1e-3), damping=0.05)
    assert np.all(np.isfinite(wrench))
    assert np.linalg.norm(wrench) < 1.0
