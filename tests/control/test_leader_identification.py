"""Identification on a virtual GELLO whose masses differ from the estimate (issue 17).

The arm's true masses are planted (printed parts 40-50 % off, a handle twice as heavy);
the procedure only sees what a real GELLO gives: joint angles and Present Current.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.leader_identification import (
    base_parameters,
    fit_gravity_parameters,
    identification_poses,
    identify_leader,
)
from gelloforce.control.leader_model import LeaderInertialEstimate, LeaderModel
from gelloforce.control.loop import LoopConfig, TeleopLoop

PLANTED = LeaderInertialEstimate().scaled((1.5, 0.6, 1.4, 0.7, 1.5, 0.6, 1.4), handle_factor=2.0)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(
        SimRigConfig(task=None, leader_dynamics=LeaderDynamicsConfig(estimate=PLANTED))
    )
    rig.gello.hand.enabled = False  # hands off while GELLO moves itself
    nominal = LeaderModel()
    result = identify_leader(
        rig.leader, rig.gello.step, nominal, identification_poses(nominal, n=16)
    )
    yield rig, nominal, result
    rig.close()


def test_identification_recovers_the_planted_mass_parameters(identified, capsys):
    _, nominal, result = identified
    true = LeaderModel(PLANTED)
    beta_true = base_parameters(nominal, true.gravity_parameters)
    beta_fit = base_parameters(nominal, result.params)
    beta_prior = base_parameters(nominal, nominal.gravity_parameters)
    # Compare the base parameters that carry weight (at least 5 % of the largest).
    big = np.abs(beta_true) >= 0.05 * np.abs(beta_true).max()
    err_fit = np.abs(beta_fit - beta_true)[big] / np.abs(beta_true)[big]
    err_prior = np.abs(beta_prior - beta_true)[big] / np.abs(beta_true)[big]
    with capsys.disabled():
        print(
            f"\n  {big.sum()} base parameters, relative error: fit max {err_fit.max():.3f}, "
            f"estimate max {err_prior.max():.3f}; residual {1e3 * result.residual_rms_nm:.2f}"
            f" mNm rms (estimate {1e3 * result.prior_residual_rms_nm:.1f})"
        )
    assert err_prior.max() > 0.2  # the estimate is really off...
    assert err_fit.max() < 0.10  # ...and the fit recovers every weighty one within 10 %
    # The light ones too, measured against the largest (their own size is near zero).
    scale = np.abs(beta_true).max()
    assert np.abs(beta_fit - beta_true).max() < 0.01 * scale
    # The same in torques: gravity at fresh poses within 10 % (the estimate is not).
    fitted = nominal.with_gravity_parameters(result.params)
    for q in identification_poses(nominal, n=10, seed=7):
        g_true = true.gravity(q)
        assert np.linalg.norm(fitted.gravity(q) - g_true) < 0.1 * np.linalg.norm(g_true)


def test_identified_masses_round_trip_the_calibration_file(identified, tmp_path):
    rig, _, result = identified
    path = GelloCalibration(
        joint_signs=rig.calibration.joint_signs,
        joint_offsets_rad=rig.calibration.joint_offsets_rad,
        gravity_parameters=tuple(result.params.tolist()),
    ).save(tmp_path / "gello.toml")
    assert "[dynamics]" in path.read_text()
    loaded = GelloCalibration.load(path)
    assert np.allclose(loaded.gravity_parameters, result.params, atol=1e-5)


def test_compensation_with_the_identified_model_holds_the_heavier_arm(identified):
    """Released in a pose, the nominal model lets the planted arm drift; the fit does not."""
    import dataclasses

    rig, nominal, result = identified
    q_pose = identification_poses(nominal, n=1, seed=3)[0]
    drift = {}
    for name, params in (("estimate", None), ("identified", result.params)):
        rig.leader.calibration = dataclasses.replace(
            rig.calibration, gravity_parameters=None if params is None else tuple(params)
        )
        loop = TeleopLoop.for_rig(rig, LoopConfig(compensation=True))
        rig.gello.physics.q_rad[:7] = q_pose
        rig.gello.physics.dq_rad_s[:] = 0.0
        rig.gello.hand.set_target(q_pose, 0.0)
        rig.gello.hand.enabled = True
        for _ in range(50):  # held still for 1 s, then let go
            loop.tick()
        rig.gello.hand.enabled = False
        start = rig.gello.true_joint_positions()
        for _ in range(50):
            loop.tick()
        drift[name] = float(np.abs(rig.gello.true_joint_positions() - start).max())
    rig.leader.calibration = rig.calibration
    assert drift["identified"] < 0.02 < drift["estimate"], drift


def test_fit_needs_data():
    with pytest.raises(ValueError):
        fit_gravity_parameters(LeaderModel(), [])
