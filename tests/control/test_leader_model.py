"""The leader's URDF and model: scaled Panda kinematics, gravity as the potential's gradient."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.dynamics import PandaDynamics
from gelloforce.control.leader_model import (
    GELLO_LENGTH_SCALE,
    LeaderInertialEstimate,
    LeaderModel,
    leader_urdf,
)


@pytest.fixture(scope="module")
def model() -> LeaderModel:
    return LeaderModel()


def _poses(n: int, model: LeaderModel, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower_limit_rad, model.upper_limit_rad, (n, 7))


def test_urdf_is_the_panda_at_gello_scale(model):
    panda = PandaDynamics()
    for q in _poses(5, model):
        # Same axes, lengths x 0.6: the handle Jacobian is the Panda flange's, linear rows
        # scaled (frames coincide up to the hand's fixed -45 deg yaw, which the linear part
        # of a point at the flange origin does not see).
        expected = panda.jacobian(q, frame="panda_link8", length_scale=GELLO_LENGTH_SCALE)
        assert np.allclose(model.handle_jacobian(q), expected, atol=1e-9)
    assert np.allclose(model.lower_limit_rad, panda.model.lowerPositionLimit)
    assert "<robot" in leader_urdf() and "gello_handle" in leader_urdf()


def test_mass_is_the_documented_estimate(model):
    est = LeaderInertialEstimate()
    expected = (
        sum(est.printed_link_mass_kg)
        + 6 * est.servo_mass_kg
        + est.handle_mass_kg
        + est.trigger_servo_mass_kg
    )
    assert model.total_mass_kg == pytest.approx(expected)
    assert 0.2 < model.total_mass_kg < 0.4  # a 3D-printed arm with eight XL330s


def test_gravity_is_the_gradient_of_potential_energy(model):
    import pinocchio as pin

    def potential(q):
        return pin.computePotentialEnergy(model.model, model.data, q)

    for q in _poses(5, model, seed=1):
        h = 1e-6
        grad = np.array(
            [(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(7)]
        )
        assert np.allclose(model.gravity(q), grad, atol=1e-7)


def test_regressor_reproduces_gravity_and_parameters_round_trip(model):
    params = model.gravity_parameters
    assert params.shape == (28,)
    for q in _poses(5, model, seed=2):
        assert np.allclose(model.gravity_regressor(q) @ params, model.gravity(q), atol=1e-12)
    heavier = params.copy()
    heavier[4:8] *= 1.3  # link 2: mass and first moment x 1.3, same centre of mass
    other = model.with_gravity_parameters(heavier)
    q = np.array(PANDA_HOME_RAD)
    assert np.allclose(other.gravity(q), model.gravity_regressor(q) @ heavier)
    with pytest.raises(ValueError, match="masses"):
        model.with_gravity_parameters(-params)


def test_estimate_validation():
    with pytest.raises(ValueError):
        LeaderInertialEstimate(printed_link_mass_kg=(0.01,) * 6)
    with pytest.raises(ValueError):
        LeaderInertialEstimate(servo_mass_kg=0.0)
    scaled = LeaderInertialEstimate().scaled((2.0,) * 7, handle_factor=0.5)
    assert scaled.printed_link_mass_kg[0] == pytest.approx(0.04)
    assert scaled.handle_mass_kg == pytest.approx(0.01)
