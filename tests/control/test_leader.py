"""The GELLO leader on the driver: angles follow the hand, currents move the joints."""

import math

import numpy as np
import pytest

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.leader import GelloLeader

SIGNS = (1, -1, 1, 1, -1, 1, 1, 1)
OFFSETS = tuple(k * math.pi / 2 for k in (0, 1, -1, 2, 0, -1, 1)) + (0.0,)
Q0 = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0)


@pytest.fixture
def leader():
    from gelloforce.control.dynamixel.bus import DynamixelBus
    from gelloforce.sim.transports import InProcessPort
    from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

    gello = VirtualGello(
        VirtualGelloConfig(
            baud_rate_bps=4_000_000, joint_offsets_rad=OFFSETS, joint_signs=SIGNS, initial_q_rad=Q0
        )
    )
    port = InProcessPort(gello)
    port.openPort()
    port.setBaudRate(4_000_000)
    cal = GelloCalibration(
        joint_signs=SIGNS[:7], joint_offsets_rad=OFFSETS[:7], gripper_closed_rad=0.9
    )
    leader = GelloLeader(DynamixelBus(port), cal)
    leader.connect()
    yield leader, gello
    leader.disconnect()


def test_joint_angles_follow_the_simulated_hand(leader):
    leader, gello = leader
    assert np.allclose(leader.read().q_rad, Q0[:7], atol=2e-3)
    target = np.array(Q0[:7]) + np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.2, 0.4])
    gello.hand.set_target(target, 1.0)
    for _ in range(300):
        gello.step(0.01)
    state = leader.read()
    assert np.allclose(state.q_rad, target, atol=0.03)
    assert state.gripper > 0.9
    assert np.allclose(state.q_rad, gello.true_joint_positions(), atol=2e-3)


def test_goal_current_moves_each_joint_in_the_commanded_direction(leader):
    leader, gello = leader
    gello.hand.enabled = False  # nobody holds the arm
    for joint in range(7):
        q0 = leader.read().q_rad[joint]
        tau = np.zeros(7)
        tau[joint] = 0.1  # positive joint torque, whatever the servo's mounting sign
        sent = leader.command_torque(tau)
        assert np.sign(sent[joint]) == SIGNS[joint]
        for _ in range(20):
            gello.step(0.005)
            leader.read()  # traffic every 5 ms keeps the servos' Bus Watchdog (100 ms) fed
        leader.zero_torque()
        assert leader.read().q_rad[joint] > q0 + 0.01, f"joint {joint + 1}"


def test_commanded_current_is_clipped_below_the_current_limit(leader):
    leader, _ = leader
    sent = leader.command_torque(np.full(7, 50.0))
    assert np.all(np.abs(sent[:7]) <= 0.8 * 1750 + 1)
    assert np.allclose(leader.max_torque_nm(), 0.8 * 1.75 * 0.52 / 1.47, rtol=1e-6)


def test_bus_watchdog_stops_the_servos_when_the_host_goes_quiet(leader):
    leader, gello = leader
    gello.hand.enabled = False
    leader.command_torque(np.full(7, 0.1))
    for _ in range(30):
        gello.step(0.01)  # 300 ms without a packet: a crashed host
    assert np.allclose(gello.motor_torques_nm()[:7], 0.0)
