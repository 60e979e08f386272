"""`gelloforce calibrate` and `doctor` against `gelloforce virtual-gello` on a real pty."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelloforce.app.cli import main
from gelloforce.control.calibration import PANDA_HOME_RAD, GelloCalibration
from tests.sim.virtual_gello_cli import initial_q_arg, running_virtual_gello

PLANTED = [0.0, math.pi / 2, -math.pi, 0.0, math.pi / 2, -math.pi / 2, math.pi, 0.0]
SIGNS = [1, 1, -1, 1, -1, 1, 1, 1]


def test_calibration_recovers_planted_offsets(tmp_path, capsys):
    # The emulated arm rests in the home pose with quarter-turn offsets planted.
    home = [*PANDA_HOME_RAD]
    with running_virtual_gello(
        "--offsets",
        initial_q_arg(PLANTED),
        "--signs",
        ",".join(str(s) for s in SIGNS),
        "--initial-q",
        initial_q_arg([*home, 0.0]),
    ) as port:
        out = tmp_path / "gello.toml"
        rc = main(
            [
                "calibrate",
                "--port",
                port,
                "--signs",
                ",".join(str(s) for s in SIGNS[:7]),
                "--out",
                str(out),
            ]
        )
        assert rc == 0, capsys.readouterr()
    cal = GelloCalibration.load(out)
    assert np.allclose(cal.joint_offsets_rad, PLANTED[:7], atol=1e-6)
    assert cal.joint_signs == tuple(SIGNS[:7])


def test_calibration_refuses_a_far_pose_naming_the_joint(tmp_path, capsys):
    q = [*PANDA_HOME_RAD]
    q[2] += 0.6
    with running_virtual_gello("--initial-q", initial_q_arg([*q, 0.0])) as port:
        rc = main(["calibrate", "--port", port, "--out", str(tmp_path / "x.toml")])
    assert rc == 2
    assert "joint 3 is 0.60 rad" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_doctor_reports_servos_and_advice(capsys):
    with running_virtual_gello("--baud", "57600") as port:
        rc = main(["doctor", "--port", port, "--baud", "57600"])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.count("XL330-M288") == 7 and "XL330-M077" in out
    assert "57600 bps" in out and "return delay 500 us" in out
    assert "set Baud Rate to 4 Mbps" in out and "Return Delay Time to 0" in out
    assert "latency timer" in out
    # The host's side of the real-time set-up, as this machine has it.
    from gelloforce.control.realtime_setup import cpu_latency_writable, fifo_allowed

    assert ("SCHED_FIFO allowed" if fifo_allowed() else "SCHED_FIFO not allowed") in out
    assert ("request possible" if cpu_latency_writable() else "request not possible") in out
    assert ("rtprio" in out) is not fifo_allowed()


def test_doctor_on_a_missing_port_is_a_clear_error(capsys):
    assert main(["doctor", "--port", "/dev/does-not-exist"]) == 2
    assert "/dev/does-not-exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    "verb",
    [
        "virtual-gello",
        "doctor",
        "calibrate",
        "control",
        "record",
        "replay",
        "train",
        "eval",
        "experiment",
        "study",
    ],
)
def test_every_verb_has_help_with_an_example(verb, capsys):
    with pytest.raises(SystemExit) as exc:
        main([verb, "--help"])
    assert exc.value.code == 0
    assert "example" in capsys.readouterr().out.lower()


def test_calibrate_dynamics_needs_the_calibration_file(tmp_path, capsys):
    rc = main(["calibrate", "--port", "/dev/null", "--dynamics"])
    assert rc == 2 and "--dynamics needs --calibration" in capsys.readouterr().err
    rc = main(["calibrate", "--port", "/dev/null", "--dynamics", "--calibration",
               str(tmp_path / "missing.toml")])  # fmt: skip
    assert rc == 2 and "missing.toml" in capsys.readouterr().err


def test_calibrate_dynamics_writes_the_masses_into_the_calibration(tmp_path, monkeypatch, capsys):
    """`calibrate --dynamics` on a virtual GELLO with gravity (in-process, simulated time):
    the [dynamics] table is added, everything else in the file is kept."""
    import argparse
    import contextlib

    from gelloforce.app.commands import leader as commands
    from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None, leader_dynamics=LeaderDynamicsConfig()))
    rig.gello.hand.enabled = False  # hands off while GELLO moves itself
    path = rig.calibration.save(tmp_path / "gello.toml")
    monkeypatch.setattr(commands, "_open_bus", lambda args: contextlib.nullcontext(rig.bus))
    args = argparse.Namespace(calibration=str(path), out=None, poses=3, port="virtual", baud=0)
    try:
        assert commands.calibrate_dynamics(args, wait=rig.gello.step) == 0
    finally:
        rig.close()
    out = capsys.readouterr().out
    assert "pose 3/3 held" in out and "link masses (kg" in out and "residual" in out
    loaded = GelloCalibration.load(path)
    assert loaded.gravity_parameters is not None and len(loaded.gravity_parameters) == 28
    assert loaded.joint_offsets_rad == pytest.approx(rig.calibration.joint_offsets_rad, abs=1e-6)
    assert loaded.joint_signs == rig.calibration.joint_signs
    assert "[dynamics]" in path.read_text()
