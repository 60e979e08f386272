"""PandaDynamics: Jacobians against finite differences, M and C identities, model error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gelloforce.control.dynamics import ModelError, PandaDynamics, panda_urdf_path
from gelloforce.control.follower.panda_constants import HOME_Q_RAD, Q_MAX_RAD, Q_MIN_RAD

DYN = PandaDynamics()

unit_vectors = arrays(np.float64, 7, elements=st.floats(0.05, 0.95))
joint_configs = unit_vectors.map(lambda u: Q_MIN_RAD + u * (Q_MAX_RAD - Q_MIN_RAD))
velocities = arrays(np.float64, 7, elements=st.floats(-2.0, 2.0))


def test_urdf_found_in_example_robot_data():
    path = panda_urdf_path()
    assert path.name == "panda.urdf" and path.is_file()


def test_home_pose_points_the_hand_down_in_front_of_the_base():
    t_base_hand = DYN.forward_kinematics(HOME_Q_RAD)
    np.testing.assert_allclose(t_base_hand[:3, 2], [0, 0, -1], atol=1e-6)
    x, y, z = DYN.forward_kinematics(HOME_Q_RAD, frame="panda_hand_tcp")[:3, 3]
    assert 0.25 < x < 0.35 and abs(y) < 1e-9 and 0.4 < z < 0.55


@settings(max_examples=25, deadline=None)
@given(q=joint_configs)
def test_jacobian_matches_finite_differences_of_forward_kinematics(q):
    eps = 1e-6
    for frame in ("panda_hand", "panda_link8", "panda_hand_tcp"):
        jac = DYN.jacobian(q, frame=frame)
        t0 = DYN.forward_kinematics(q, frame=frame)
        numeric = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            t1 = DYN.forward_kinematics(q + dq, frame=frame)
            numeric[:3, i] = (t1[:3, 3] - t0[:3, 3]) / eps
            # world-aligned angular velocity: log(R1 R0^T) / eps
            numeric[3:, i] = pin.log3(t1[:3, :3] @ t0[:3, :3].T) / eps
        np.testing.assert_allclose(jac, numeric, atol=1e-5)


@settings(max_examples=10, deadline=None)
@given(q=joint_configs, scale=st.floats(0.3, 1.5))
def test_scaled_jacobian_scales_only_the_linear_rows(q, scale):
    jac = DYN.jacobian(q)
    scaled = DYN.jacobian(q, length_scale=scale)
    np.testing.assert_allclose(scaled[:3], scale * jac[:3])
    np.testing.assert_allclose(scaled[3:], jac[3:])


@settings(max_examples=20, deadline=None)
@given(q=joint_configs, dq=velocities)
def test_coriolis_satisfies_mdot_equals_c_plus_ct(q, dq):
    eps = 1e-6
    m_dot = (DYN.mass_matrix(q + eps * dq) - DYN.mass_matrix(q - eps * dq)) / (2 * eps)
    c = DYN.coriolis(q, dq)
    np.testing.assert_allclose(m_dot, c + c.T, atol=1e-6)


@settings(max_examples=20, deadline=None)
@given(q=joint_configs)
def test_mass_matrix_is_symmetric_positive_definite_with_armature(q):
    m = DYN.mass_matrix(q)
    np.testing.assert_allclose(m, m.T)
    assert np.linalg.eigvalsh(m).min() > 0
    bare = PandaDynamics(armature_kgm2=0.0).mass_matrix(q)
    np.testing.assert_allclose(m - bare, 0.1 * np.eye(7), atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(q=joint_configs, dq=velocities)
def test_momentum_terms_are_the_three_methods_exactly(q, dq):
    p, coriolis_t_dq, g = DYN.momentum_terms(q, dq)
    np.testing.assert_array_equal(p, DYN.mass_matrix(q) @ dq)
    np.testing.assert_array_equal(coriolis_t_dq, DYN.coriolis(q, dq).T @ dq)
    np.testing.assert_array_equal(g, DYN.gravity(q))


def test_dynamics_results_are_exactly_symmetric_and_never_alias_each_other():
    # The methods return Pinocchio's arrays without copying them: that is only safe
    # while the bindings hand out a fresh array per call (and mirror M's triangle).
    q, dq = HOME_Q_RAD + 0.2, np.linspace(-1.0, 1.0, 7)
    m = DYN.mass_matrix(q)
    np.testing.assert_array_equal(m, m.T)
    for method, args in ((DYN.mass_matrix, (q,)), (DYN.gravity, (q,)), (DYN.coriolis, (q, dq))):
        first = method(*args)
        kept = first.copy()
        second = method(*(a + 0.1 for a in args))
        assert not np.shares_memory(first, second)
        np.testing.assert_array_equal(first, kept)


@settings(max_examples=20, deadline=None)
@given(q=joint_configs)
def test_gravity_is_the_gradient_of_potential_energy(q):
    eps = 1e-6
    model, data = DYN.model, DYN.model.createData()

    def potential(qq):
        return pin.computePotentialEnergy(model, data, qq)

    numeric = np.array(
        [(potential(q + eps * e) - potential(q - eps * e)) / (2 * eps) for e in np.eye(7)]
    )
    np.testing.assert_allclose(DYN.gravity(q), numeric, atol=1e-5)


def test_perturbed_model_is_seeded_and_a_few_percent_off():
    error = ModelError(mass_rel_std=0.05, com_std_m=0.003, inertia_rel_std=0.05, seed=3)
    a, b = DYN.perturbed(error), DYN.perturbed(error)
    c = DYN.perturbed(ModelError(seed=4))
    q = HOME_Q_RAD + 0.3
    np.testing.assert_array_equal(a.gravity(q), b.gravity(q))
    assert not np.allclose(a.gravity(q), c.gravity(q))
    g_nominal, g_perturbed = DYN.gravity(q), a.gravity(q)
    assert 0 < np.abs(g_perturbed - g_nominal).max() < 0.2 * np.abs(g_nominal).max()
    # the nominal model is untouched
    np.testing.assert_array_equal(DYN.gravity(q), g_nominal)


@pytest.mark.parametrize(
    "kwargs", [{"mass_rel_std": -0.1}, {"com_std_m": float("nan")}, {"inertia_rel_std": 0.6}]
)
def test_model_error_rejects_bad_values(kwargs):
    with pytest.raises(ValueError):
        ModelError(**kwargs)


def test_unknown_frame_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown frame 'flange'.*panda_hand"):
        DYN.jacobian(HOME_Q_RAD, frame="flange")
