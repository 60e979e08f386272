"""The virtual GELLO's rigid-body arm: gravity, coupled dynamics, stiction."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig, RigidBodyLeaderPhysics
from gelloforce.sim.leader_physics import DriveCommand, LeaderPhysics
from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

Q0 = np.array([*PANDA_HOME_RAD, 0.0])
KT = 0.52 / 1.47


def current_drive(goal_current_a: np.ndarray) -> DriveCommand:
    drive = DriveCommand.idle(8)
    drive.torque_on[:] = True
    drive.current_limit_a[:] = 1.75
    drive.torque_constant_nm_per_a[:] = KT
    drive.goal_current_a[:] = goal_current_a
    return drive


def test_gravity_is_opt_in_on_the_virtual_gello():
    assert type(VirtualGello().physics) is LeaderPhysics
    gello = VirtualGello(VirtualGelloConfig(rigid_body=LeaderDynamicsConfig()))
    assert isinstance(gello.physics, RigidBodyLeaderPhysics)


def test_released_arm_sags_and_the_model_current_holds_it():
    free = RigidBodyLeaderPhysics(q_rad=Q0)
    free.step(0.5, DriveCommand.idle(8))
    assert np.abs(free.q_rad[:7] - Q0[:7]).max() > 0.3
    held = RigidBodyLeaderPhysics(q_rad=Q0)
    current = np.append(held.true_gravity_nm() / KT, 0.0)
    held.step(0.5, current_drive(current))
    assert np.abs(held.q_rad - Q0).max() < 1e-6
    assert np.allclose(held.motor_torque_nm[:7], held.true_gravity_nm(), atol=1e-12)


def test_energy_is_conserved_without_friction():
    frictionless = LeaderDynamicsConfig(
        static_friction_nm=(0.0,) * 7,
        coulomb_friction_nm=(0.0,) * 7,
        viscous_nms_per_rad=(0.0,) * 7,
    )
    physics = RigidBodyLeaderPhysics(frictionless, q_rad=Q0)
    physics.config = type(physics.config)(dt_s=2e-4)  # fine step: the integrator's error
    model = physics.model

    def energy() -> float:
        import pinocchio as pin

        q, dq = physics.q_rad[:7], physics.dq_rad_s[:7]
        kinetic = 0.5 * dq @ model.mass_matrix(q) @ dq
        return kinetic + pin.computePotentialEnergy(model.model, model.data, q)

    e0 = energy()
    physics.step(0.15, DriveCommand.idle(8))  # falls freely, still clear of the stops
    q, dq = physics.q_rad[:7], physics.dq_rad_s[:7]
    assert np.all((q > model.lower_limit_rad) & (q < model.upper_limit_rad))
    kinetic = 0.5 * dq @ model.mass_matrix(q) @ dq
    assert kinetic > 0.01  # J: it really fell
    assert abs(energy() - e0) < 0.02 * kinetic


@pytest.mark.parametrize("fraction, moves", [(0.8, False), (1.3, True)])
def test_stiction_holds_below_breakaway_and_slips_above(fraction: float, moves: bool):
    dynamics = LeaderDynamicsConfig()
    physics = RigidBodyLeaderPhysics(dynamics, q_rad=Q0)
    current = np.append(physics.true_gravity_nm() / KT, 0.0)
    current[0] += fraction * dynamics.static_friction_nm[0] / KT  # joint 1: no gravity
    physics.step(1.0, current_drive(current))
    moved = abs(physics.q_rad[0] - Q0[0])
    assert (moved > 0.05) if moves else (moved < 0.01), moved


def test_friction_config_validation():
    with pytest.raises(ValueError, match="coulomb"):
        LeaderDynamicsConfig(coulomb_friction_nm=(0.05,) * 7)
    with pytest.raises(ValueError):
        LeaderDynamicsConfig(static_friction_nm=(0.02,) * 6)
