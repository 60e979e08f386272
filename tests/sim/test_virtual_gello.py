"""The virtual GELLO's physics and firmware behaviour, driven through the unmodified SDK."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import pytest

from gelloforce.control.dynamixel.constants import StatusError
from gelloforce.control.dynamixel.control_table import Reg, control_table
from gelloforce.sim.dxl_protocol import (
    BROADCAST_ID,
    Instruction,
    PacketParser,
    encode_packet,
)
from gelloforce.sim.leader_physics import DriveCommand, LeaderPhysics
from gelloforce.sim.operator_hand import OperatorHandConfig
from gelloforce.sim.transports import InProcessPort
from gelloforce.sim.virtual_gello import FaultKind, FaultSpec, VirtualGello, VirtualGelloConfig
from tests.sim.sdk_port import PatientPortHandler

pytestmark = pytest.mark.timeout(60)

XL = control_table(1200)
REPO_ROOT = Path(__file__).resolve().parents[2]


def _connect(gello: VirtualGello) -> tuple[InProcessPort, sdk.Protocol2PacketHandler]:
    port = InProcessPort(gello)
    assert port.openPort() and port.setBaudRate(gello.config.baud_rate_bps)
    return port, sdk.PacketHandler(2.0)


def _signed(raw: int, bits: int) -> int:
    return raw - (1 << bits) if raw >= 1 << (bits - 1) else raw


def _run(gello: VirtualGello, seconds: float, dt_s: float = 0.002) -> None:
    for _ in range(round(seconds / dt_s)):
        gello.step(dt_s)


def _current_mode(
    port: InProcessPort, ph: sdk.Protocol2PacketHandler, servo_id: int, current: int
) -> None:
    assert ph.write1ByteTxRx(port, servo_id, XL[Reg.OPERATING_MODE].address, 0) == (
        sdk.COMM_SUCCESS,
        0,
    )
    assert ph.write1ByteTxRx(port, servo_id, XL[Reg.TORQUE_ENABLE].address, 1) == (
        sdk.COMM_SUCCESS,
        0,
    )
    assert ph.write2ByteTxRx(port, servo_id, XL[Reg.GOAL_CURRENT].address, current & 0xFFFF) == (
        sdk.COMM_SUCCESS,
        0,
    )


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("current", [60, -60])
def test_current_mode_turns_the_shaft_in_the_sign_of_the_current(sign: int, current: int) -> None:
    gello = VirtualGello(
        VirtualGelloConfig(baud_rate_bps=4_000_000, joint_signs=(sign,) + (1,) * 7)
    )
    gello.hand.enabled = False
    port, ph = _connect(gello)
    before = _signed(ph.read4ByteTxRx(port, 1, XL[Reg.PRESENT_POSITION].address)[0], 32)
    q_before = gello.true_joint_positions()[0]
    _current_mode(port, ph, 1, current)
    _run(gello, 0.2)
    after = _signed(ph.read4ByteTxRx(port, 1, XL[Reg.PRESENT_POSITION].address)[0], 32)
    assert np.sign(after - before) == np.sign(current)
    assert np.sign(gello.true_joint_positions()[0] - q_before) == np.sign(current) * sign
    present_current = _signed(ph.read2ByteTxRx(port, 1, XL[Reg.PRESENT_CURRENT].address)[0], 16)
    assert present_current == current  # well inside the limit, so the motor draws what was asked


def test_hand_pulls_a_backdrivable_arm_to_its_target() -> None:
    gello = VirtualGello()
    target = gello.true_joint_positions() + np.array([0.4, -0.3, 0.2, -0.2, 0.5, 0.3, -0.6])
    gello.hand.set_target(target, gripper=0.8)
    _run(gello, 3.0)
    # Friction (0.01 Nm) against a 2 Nm/rad hand leaves at most ~5 mrad of error.
    np.testing.assert_allclose(gello.true_joint_positions(), target, atol=0.01)
    assert gello.true_gripper_fraction() == pytest.approx(0.8, abs=0.02)
    np.testing.assert_allclose(
        gello.hand.position_error_rad[:7], target - gello.true_joint_positions(), atol=1e-5
    )


def test_torque_off_means_no_motor_current() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    _current_mode(port, ph, 3, 200)
    assert ph.write1ByteTxRx(port, 3, XL[Reg.TORQUE_ENABLE].address, 0) == (sdk.COMM_SUCCESS, 0)
    gello.hand.set_target(gello.true_joint_positions() + 0.2)
    _run(gello, 0.2)
    assert ph.read2ByteTxRx(port, 3, XL[Reg.PRESENT_CURRENT].address)[0] == 0
    assert gello.motor_torques_nm()[2] == 0.0


def test_planted_calibration_maps_true_angles_to_counts() -> None:
    offsets = (
        math.pi / 2 + 0.03,
        -math.pi,
        0.0,
        3 * math.pi / 2 - 0.02,
        0.01,
        -math.pi / 2,
        math.pi,
        0.1,
    )
    signs = (1, -1, 1, -1, 1, 1, -1, 1)
    gello = VirtualGello(VirtualGelloConfig(joint_offsets_rad=offsets, joint_signs=signs))
    _run(gello, 0.05)
    q = gello.physics.q_rad
    counts_per_rad = XL.counts_per_rev / (2 * math.pi)
    for i, servo in enumerate(gello.servos):
        expected = gello.config.zero_count + signs[i] * (q[i] + offsets[i]) * counts_per_rad
        assert servo.get(Reg.PRESENT_POSITION) == round(expected)


def test_position_mode_tracks_goal_and_mode_5_yields_to_the_hand() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    address = XL[Reg.TORQUE_ENABLE].address
    assert ph.write1ByteTxRx(port, 2, address, 1) == (sdk.COMM_SUCCESS, 0)  # mode 3 by default
    goal = gello.servo(2).get(Reg.GOAL_POSITION) + 200
    assert ph.write4ByteTxRx(port, 2, XL[Reg.GOAL_POSITION].address, goal) == (sdk.COMM_SUCCESS, 0)
    gello.hand.enabled = False
    _run(gello, 1.0)
    assert abs(gello.servo(2).get(Reg.PRESENT_POSITION) - goal) < 10

    # Current-based position with a tiny Goal Current: the hand overpowers the servo.
    soft = VirtualGello()
    port, ph = _connect(soft)
    assert ph.write1ByteTxRx(port, 2, XL[Reg.OPERATING_MODE].address, 5) == (sdk.COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 2, XL[Reg.GOAL_CURRENT].address, 20) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 2, address, 1) == (sdk.COMM_SUCCESS, 0)
    target = soft.true_joint_positions()
    target[1] += 0.5
    soft.hand.set_target(target)
    _run(soft, 1.5)
    q = soft.true_joint_positions()[1]
    assert q > target[1] - 0.5 + 0.3  # the joint moved most of the way
    assert (
        abs(_signed(soft.servo(2).get(Reg.PRESENT_CURRENT), 16)) == 20
    )  # saturated at Goal Current


def test_hand_feels_the_motor_torque() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    _current_mode(port, ph, 1, 400)  # ~0.14 Nm pushing joint 1 away from the hand's target
    _run(gello, 1.0)
    torque = 400e-3 * gello.servos[0].spec.torque_constant_nm_per_a
    assert gello.hand.felt_torque_nm[0] == pytest.approx(torque, rel=0.1)
    assert gello.hand.position_error_rad[0] == pytest.approx(-torque / 2.0, rel=0.15)


def test_bus_watchdog_zeroes_current_when_the_host_goes_quiet() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    _current_mode(port, ph, 1, 100)
    assert ph.write1ByteTxRx(port, 1, XL[Reg.BUS_WATCHDOG].address, 5) == (
        sdk.COMM_SUCCESS,
        0,
    )  # 100 ms
    _run(gello, 0.05)
    assert gello.servo(1).get(Reg.PRESENT_CURRENT) == 100
    _run(gello, 0.1)
    assert gello.servo(1).get(Reg.PRESENT_CURRENT) == 0
    assert ph.read1ByteTxRx(port, 1, XL[Reg.BUS_WATCHDOG].address)[0] == 0xFF  # -1
    assert ph.write2ByteTxRx(port, 1, XL[Reg.GOAL_CURRENT].address, 50) == (
        sdk.COMM_SUCCESS,
        StatusError.DATA_RANGE,
    )
    assert ph.write1ByteTxRx(port, 1, XL[Reg.BUS_WATCHDOG].address, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 1, XL[Reg.GOAL_CURRENT].address, 50) == (sdk.COMM_SUCCESS, 0)


def test_xm430_reports_current_in_its_own_unit() -> None:
    gello = VirtualGello(VirtualGelloConfig(model_numbers=(1020,) + (1200,) * 6 + (1190,)))
    gello.hand.enabled = False
    port, ph = _connect(gello)
    _current_mode(port, ph, 1, 100)  # 100 x 2.69 mA
    gello.step(0.002)
    assert gello.physics.motor_current_a[0] == pytest.approx(0.269)
    assert gello.servo(1).get(Reg.PRESENT_CURRENT) == 100


def test_stepping_is_deterministic() -> None:
    def run_once() -> np.ndarray:
        gello = VirtualGello(VirtualGelloConfig(seed=7))
        gello.drop_replies(3, probability=0.5)
        port, ph = _connect(gello)
        results = [ph.ping(port, 3)[1] for _ in range(20)]
        gello.hand.set_target(gello.true_joint_positions() + 0.1)
        _run(gello, 0.3)
        return np.append(gello.physics.q_rad, results)

    np.testing.assert_array_equal(run_once(), run_once())


def test_bad_crc_instruction_gets_crc_error_reply() -> None:
    gello = VirtualGello()
    frame = bytearray(encode_packet(4, Instruction.PING))
    frame[-2] ^= 0x55
    (reply,) = PacketParser().feed(gello.handle(bytes(frame)))
    assert (reply.servo_id, reply.error) == (4, StatusError.CRC)
    broadcast = bytearray(encode_packet(BROADCAST_ID, Instruction.PING))
    broadcast[-1] ^= 0x01
    assert gello.handle(bytes(broadcast)) == b""


def test_status_return_level_suppresses_replies() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    level = XL[Reg.STATUS_RETURN_LEVEL].address
    assert ph.write1ByteTxRx(port, 5, level, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 5, XL[Reg.LED].address, 1)[0] == sdk.COMM_RX_TIMEOUT
    assert gello.servo(5).get(Reg.LED) == 1  # executed, just not acknowledged
    assert ph.read1ByteTxRx(port, 5, XL[Reg.LED].address) == (1, sdk.COMM_SUCCESS, 0)
    ph.write1ByteTxOnly(port, 5, level, 0)
    assert ph.read1ByteTxRx(port, 5, XL[Reg.LED].address)[1] == sdk.COMM_RX_TIMEOUT
    assert ph.ping(port, 5)[1] == sdk.COMM_SUCCESS  # PING is always answered


def test_changing_an_id_moves_the_servo() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    assert ph.write1ByteTxRx(port, 8, XL[Reg.ID].address, 20) == (sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 20) == (1190, sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 8)[1] == sdk.COMM_RX_TIMEOUT


def test_fault_spec_registry_and_validation() -> None:
    gello = VirtualGello()
    port, ph = _connect(gello)
    gello.inject(FaultSpec(FaultKind.SILENCE, 2))
    assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
    gello.inject(FaultSpec("unsilence", 2))
    assert ph.ping(port, 2)[1] == sdk.COMM_SUCCESS
    with pytest.raises(ValueError, match="probability"):
        FaultSpec(FaultKind.DROP_REPLIES, 1, probability=1.5)
    with pytest.raises(ValueError, match="not both"):
        FaultSpec(FaultKind.DROP_REPLIES, 1, count=1, probability=0.5)
    with pytest.raises(KeyError, match="ID 99"):
        gello.silence(99)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="joint_signs"):
        VirtualGelloConfig(joint_signs=(1, 1, 1, 1, 1, 1, 1, 0))
    with pytest.raises(ValueError, match="baud_rate_bps"):
        VirtualGelloConfig(baud_rate_bps=12345)
    with pytest.raises(ValueError, match="servo_ids"):
        VirtualGelloConfig(servo_ids=(1, 1, 2, 3, 4, 5, 6, 7))
    with pytest.raises(ValueError, match="needs 8"):
        VirtualGelloConfig(joint_offsets_rad=(0.0,) * 7)
    with pytest.raises(ValueError, match="gripper"):
        OperatorHandConfig(gripper_open_rad=0.5, gripper_closed_rad=0.5)
    with pytest.raises(ValueError, match="dt_s"):
        VirtualGello().step(float("nan"))


def test_friction_holds_a_released_joint_still() -> None:
    physics = LeaderPhysics(q_rad=np.zeros(8) - 0.5, dq_rad_s=np.full(8, 0.5))
    physics.step(0.5, DriveCommand.idle(8))
    np.testing.assert_allclose(physics.dq_rad_s, 0.0, atol=1e-3)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_cli_smoke(stop_signal: signal.Signals) -> None:
    env = dict(os.environ)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gelloforce.app.cli",
            "virtual-gello",
            "--baud",
            "1000000",
            "--seed",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
        env=env,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.startswith("virtual GELLO on /dev/pts/"), line
        assert "(8 servos, IDs 1-8" in line
        path = line.split()[3]
        port = PatientPortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        assert sdk.PacketHandler(2.0).ping(port, 1) == (1200, sdk.COMM_SUCCESS, 0)
        port.closePort()
        proc.send_signal(stop_signal)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_cli_rejects_bad_offsets() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", "--offsets", "1,2,x"],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=30,
    )
    assert result.returncode == 2
    assert "expected comma-separated numbers" in result.stderr


def test_cli_priority_and_step_before_reply() -> None:
    """Both benchmark switches start a responder that answers; a bad priority is refused."""
    bad = subprocess.run(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", "--priority", "0"],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=30,
    )
    assert bad.returncode != 0 and "--priority must be in 1..99" in bad.stderr
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", "--baud", "1000000"]
        + ["--priority", "5", "--step-before-reply"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.startswith("virtual GELLO on /dev/pts/"), line
        port = PatientPortHandler(line.split()[3])
        assert port.openPort() and port.setBaudRate(1_000_000)
        assert sdk.PacketHandler(2.0).ping(port, 1) == (1200, sdk.COMM_SUCCESS, 0)
        port.closePort()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _drive_fields(drive: DriveCommand) -> dict[str, np.ndarray]:
    return {k: np.array(v, dtype=float) for k, v in vars(drive).items()}


def test_goal_writes_refresh_the_cached_drive_command_as_a_rebuild_would() -> None:
    """Goal Current/Position written every tick: only they are re-read, with the same result.

    Any other write (here Operating Mode, with torque off) still rebuilds the whole command.
    """
    gello = VirtualGello()
    port, ph = _connect(gello)
    rng = np.random.default_rng(0)
    for reg, size in ((Reg.GOAL_CURRENT, 2), (Reg.GOAL_POSITION, 4)):
        built = gello.registers.drive_command()  # cached before the write
        writer = sdk.GroupSyncWrite(port, ph, XL[reg].address, size)
        for servo_id in range(1, 8):
            value = int(rng.integers(-200, 200)) if size == 2 else int(rng.integers(1000, 3000))
            writer.addParam(servo_id, value.to_bytes(size, "little", signed=True))
        assert writer.txPacket() == sdk.COMM_SUCCESS
        assert gello.registers.drive_command() is built  # refreshed, not rebuilt
        cached = _drive_fields(built)
        gello.registers.invalidate()
        rebuilt = _drive_fields(gello.registers.drive_command())
        for name, value in rebuilt.items():
            np.testing.assert_array_equal(cached[name], value, err_msg=name)
    before = gello.registers.drive_command()
    assert ph.write1ByteTxRx(port, 1, XL[Reg.TORQUE_ENABLE].address, 0)[1] == sdk.COMM_SUCCESS
    assert ph.write1ByteTxRx(port, 1, XL[Reg.OPERATING_MODE].address, 3)[1] == sdk.COMM_SUCCESS
    after = gello.registers.drive_command()
    assert after is not before and after.mode[0] == 3
