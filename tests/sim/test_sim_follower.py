"""SimPandaFollower: impedance tracking, limits, estimated vs true contact torque."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported

import numpy as np
import pytest

from gelloforce.control.follower import SimulatedFollower
from gelloforce.control.follower.panda_constants import (
    DQ_MAX_RAD_S,
    HOME_Q_RAD,
    Q_MAX_RAD,
    TAU_MAX_NM,
)
from gelloforce.control.follower.target_speed import MAX_COMMAND_INTERVAL_S
from gelloforce.sim.panda_scene import ROBOT_BASE_POS, add_fixed_block
from gelloforce.sim.sim_follower import SimFollowerConfig, SimPandaFollower

TICK_S = 0.02  # the paper's 50 Hz control rate


@pytest.fixture(scope="module")
def follower() -> SimPandaFollower:
    return SimPandaFollower()


@pytest.fixture()
def fresh(follower) -> SimPandaFollower:
    follower.reset()
    return follower


def run(follower, seconds, q_target=None, gripper=0.0):
    for _ in range(int(round(seconds / TICK_S))):
        if q_target is not None:
            follower.command(q_target, gripper)
        follower.advance(TICK_S)
    return follower.state()


def test_is_a_simulated_follower_from_the_registry():
    follower = SimPandaFollower(SimFollowerConfig(observer_gain_per_s=80.0))
    assert isinstance(follower, SimulatedFollower) and follower.dof == 7


def test_gravity_compensated_impedance_holds_home(fresh):
    state = run(fresh, 1.0)
    # Gravity is compensated with the estimator's (imperfect) model: millirad sag only.
    np.testing.assert_allclose(state.q_rad, HOME_Q_RAD, atol=5e-3)
    assert np.abs(state.dq_rad_s).max() < 1e-3
    assert state.time_s == pytest.approx(1.0)


def test_tracks_a_step_target(fresh):
    target = HOME_Q_RAD + np.array([0.04, -0.04, 0.04, 0.04, -0.04, 0.04, 0.04])
    used = fresh.command(target, 0.0)
    np.testing.assert_allclose(used, target)
    state = run(fresh, 1.5)
    np.testing.assert_allclose(state.q_rad, target, atol=6e-3)


def test_targets_are_clipped_to_joint_limits_and_max_step(fresh):
    far = Q_MAX_RAD + 1.0
    used = fresh.command(far, 0.0)  # the first command: one 50 Hz tick's worth of speed
    np.testing.assert_allclose(used, HOME_Q_RAD + DQ_MAX_RAD_S * MAX_COMMAND_INTERVAL_S)
    for _ in range(2000):
        used = fresh.command(far, 0.0)  # no time passes: a millisecond's worth each
    np.testing.assert_allclose(used, Q_MAX_RAD - fresh.config.joint_limit_margin_rad)


def test_the_targets_speed_net_is_a_speed_whatever_the_loops_rate(fresh):
    """A fixed step per command (0.05 rad) was 2.5 rad/s at 50 Hz but 25 rad/s at
    500 Hz: no net where the loop runs fast. The target now moves at most the Panda's
    joint velocity limits times the time since the previous command."""
    far = Q_MAX_RAD + 1.0
    for rate_hz in (50.0, 500.0):
        fresh.reset()
        fresh.command(HOME_Q_RAD, 0.0)
        start = fresh.q_target_rad
        ticks = int(rate_hz * 0.2)  # 0.2 s of commands at this rate
        for _ in range(ticks):
            fresh.advance(1.0 / rate_hz)
            used = fresh.command(far, 0.0)
        # 0.2 s at the velocity limits, wherever the loop ran (far is further still)
        np.testing.assert_allclose(used - start, DQ_MAX_RAD_S * 0.2, rtol=1e-6)
    fresh.hold()  # after a hold or a pause, a command moves one 50 Hz tick's worth
    q = fresh.q_target_rad
    fresh.advance(1.0)
    np.testing.assert_allclose(
        fresh.command(far, 0.0) - q, DQ_MAX_RAD_S * MAX_COMMAND_INTERVAL_S, rtol=1e-6
    )


def test_velocity_and_torque_limits_hold_on_a_large_move(fresh):
    target = HOME_Q_RAD + np.array([1.5, 0.8, -1.5, 1.2, 1.5, -1.0, 2.0])
    max_dq = np.zeros(7)
    for _ in range(100):
        fresh.command(target, 0.0)
        fresh.advance(TICK_S)
        max_dq = np.maximum(max_dq, np.abs(fresh.state().dq_rad_s))
        assert np.all(np.abs(fresh.data.ctrl[:7]) <= TAU_MAX_NM + 1e-9)
    assert np.all(max_dq <= DQ_MAX_RAD_S * 1.02)
    # the desired set-point itself never moves faster than dq_max
    assert max_dq.max() > 0.5


@pytest.mark.parametrize("bad", [np.full(7, np.nan), np.zeros(6), np.zeros((7, 1))])
def test_bad_commands_are_rejected(fresh, bad):
    with pytest.raises(ValueError, match="q_target_rad"):
        fresh.command(bad, 0.0)


def test_hold_freezes_at_measured_position(fresh):
    fresh.command(HOME_Q_RAD + 0.05, 0.0)
    fresh.advance(0.01)
    fresh.hold()
    held = fresh.state().q_rad
    np.testing.assert_allclose(fresh.q_target_rad, held)
    state = run(fresh, 0.3)
    np.testing.assert_allclose(state.q_rad, held, atol=0.01)


def test_gripper_closes_and_opens(fresh):
    assert run(fresh, 0.5, HOME_Q_RAD, gripper=1.0).gripper > 0.95
    assert run(fresh, 0.5, HOME_Q_RAD, gripper=0.0).gripper < 0.05


def test_uneven_ticks_keep_simulated_time_exact(fresh):
    for _ in range(8):
        fresh.advance(0.0025)
    assert fresh.state().time_s == pytest.approx(0.02)


def test_free_motion_estimate_is_small_but_not_zero(fresh):
    estimates = []
    for k in range(100):
        t = k * TICK_S
        fresh.command(HOME_Q_RAD + 0.3 * np.sin(2 * np.pi * 0.5 * t + np.arange(7)), 0.0)
        fresh.advance(TICK_S)
        state = fresh.state()
        np.testing.assert_array_equal(state.tau_ext_true_nm, np.zeros(7))
        estimates.append(state.tau_ext_nm)
    estimates = np.array(estimates)
    assert np.abs(estimates).max() < 3.0  # like a real Panda in free motion
    assert estimates.std(axis=0).min() > 0.005
    assert np.abs(estimates).max() > 0.1


def test_estimate_with_exact_model_and_no_noise_is_near_zero():
    follower = SimPandaFollower(SimFollowerConfig.exact())
    state = run(follower, 1.0, HOME_Q_RAD + 0.2)
    assert np.abs(state.tau_ext_nm).max() < 0.1


def test_runs_are_deterministic():
    def trace():
        follower = SimPandaFollower(SimFollowerConfig())
        return np.array([run(follower, TICK_S, HOME_Q_RAD + 0.1).tau_ext_nm for _ in range(10)])

    np.testing.assert_array_equal(trace(), trace())


def test_reset_goes_home_at_time_zero(fresh):
    run(fresh, 0.2, HOME_Q_RAD + 0.1)
    fresh.reset()
    state = fresh.state()
    np.testing.assert_array_equal(state.q_rad, HOME_Q_RAD)
    assert state.time_s == 0.0
    with pytest.raises(ValueError, match="outside"):
        fresh.reset(Q_MAX_RAD + 0.1)


def test_renders_wrist_and_scene(fresh):
    for camera in ("wrist", "scene"):
        image = fresh.render(camera, 64, 48)
        assert image.shape == (48, 64, 3) and image.dtype == np.uint8
    with pytest.raises(ValueError, match="unknown camera"):
        fresh.render("top", 64, 48)


# -- contact: push the hand down into a fixed block ------------------------------------


def push_into_block(depth_m=0.06):
    follower = SimPandaFollower(SimFollowerConfig(scene_extras=(_block_under_hand,)))
    dyn = follower.nominal_dynamics
    q0 = HOME_Q_RAD.copy()
    p0 = dyn.forward_kinematics(q0, "panda_hand_tcp")[:3, 3]
    run(follower, 0.3)
    estimates, truths = [], []
    n = 120
    for k in range(n):
        depth = depth_m * np.interp(k, [0, 40, 80, n], [0, 1, 1, 0])
        q = q0.copy()
        for _ in range(3):  # Jacobian IK on the nominal model: TCP straight down
            jac = dyn.jacobian(q, frame="panda_hand_tcp")[:3]
            p = dyn.forward_kinematics(q, "panda_hand_tcp")[:3, 3]
            q = q + np.linalg.pinv(jac) @ (p0 - [0, 0, depth] - p)
        follower.command(q, 0.0)
        follower.advance(TICK_S)
        state = follower.state()
        estimates.append(state.tau_ext_nm)
        truths.append(state.tau_ext_true_nm)
    return follower, np.array(estimates), np.array(truths)


def _block_under_hand(spec):
    # TCP at home is ~0.487 m above the base; block top 0.05 m below it
    top_z = ROBOT_BASE_POS[2] + 0.437
    add_fixed_block(spec, [0.307, 0.0, top_z - 0.05], [0.06, 0.06, 0.05])


@pytest.fixture(scope="module")
def pushed():
    return push_into_block()


def test_estimate_tracks_true_contact_torque(pushed):
    _, est, true = pushed
    loaded = np.abs(true).max(axis=0) > 1.0
    assert loaded.sum() >= 3  # joints 2, 4, 6 carry a vertical push at home
    for j in np.flatnonzero(loaded):
        assert np.corrcoef(est[:, j], true[:, j])[0, 1] >= 0.9
        peak = np.argmax(np.abs(true[:, j]))
        assert est[peak, j] == pytest.approx(true[peak, j], rel=0.2, abs=0.5)


def test_contact_torque_has_franka_sign(pushed):
    follower, est, true = pushed
    # The robot pushes the block down (-z world): the torque it applies to the
    # environment is J^T F with F = (0, 0, -|F|) -- Franka's tau_ext_hat convention.
    peak = np.argmax(np.abs(true).sum(axis=1))
    jac = follower.nominal_dynamics.jacobian(HOME_Q_RAD, frame="panda_hand_tcp")
    expected_direction = jac[:3].T @ np.array([0.0, 0.0, -1.0])
    for j in (1, 3):
        assert np.sign(true[peak, j]) == np.sign(expected_direction[j])
        assert np.sign(est[peak, j]) == np.sign(expected_direction[j])
    # recover the wrench at the TCP: tens of newtons, mostly downward (plus friction)
    wrench = np.linalg.lstsq(jac.T, true[peak], rcond=None)[0]
    assert wrench[2] < -10 and abs(wrench[2]) > 3 * np.abs(wrench[:2]).max()
