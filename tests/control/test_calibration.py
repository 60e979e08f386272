"""Offsets in quarter turns, sign detection, refusal of a wrong pose, and the TOML file."""

import math

import numpy as np
import pytest

from gelloforce.control.calibration import (
    PANDA_HOME_RAD,
    CalibrationError,
    GelloCalibration,
    detect_signs,
    solve_offsets,
)

SIGNS = (1, -1, 1, -1, 1, -1, 1)
OFFSETS = tuple(k * math.pi / 2 for k in (0, 1, -2, 3, 1, 0, -1))


def _servo_angles(q, signs=SIGNS, offsets=OFFSETS, error=0.0):
    # Inverse of q = sign * theta - offset, plus a small mechanical error.
    return np.array([s * (qi + o) for qi, s, o in zip(q, signs, offsets, strict=True)]) + error


def test_recovers_quarter_turn_offsets_despite_small_pose_error():
    theta = _servo_angles(PANDA_HOME_RAD, error=np.linspace(-0.1, 0.1, 7))
    result = solve_offsets(theta, SIGNS, PANDA_HOME_RAD)
    assert np.allclose(result.offsets_rad, OFFSETS)
    assert max(abs(r) for r in result.residuals_rad) <= 0.1 + 1e-9


def test_far_pose_is_refused_naming_the_joint():
    q = list(PANDA_HOME_RAD)
    q[3] += 0.6  # joint 4 is 0.6 rad away from the calibration pose
    with pytest.raises(CalibrationError, match="joint 4 is 0.60 rad"):
        solve_offsets(_servo_angles(q), SIGNS, PANDA_HOME_RAD)


def test_signs_detected_from_two_poses():
    pose_b = np.array(PANDA_HOME_RAD) + 0.3
    signs = detect_signs(
        _servo_angles(PANDA_HOME_RAD), _servo_angles(pose_b), PANDA_HOME_RAD, pose_b
    )
    assert signs == SIGNS
    with pytest.raises(CalibrationError, match="joint"):
        detect_signs(np.zeros(7), np.zeros(7), PANDA_HOME_RAD, pose_b)


def test_file_round_trip_and_hand_edit(tmp_path):
    cal = GelloCalibration(joint_signs=SIGNS, joint_offsets_rad=OFFSETS, notes="bench GELLO #2")
    path = cal.save(tmp_path / "gello.toml")
    text = path.read_text()
    assert "offsets_rad" in text and "bench GELLO #2" in text
    path.write_text(text.replace("closed_rad = 0.800000", "closed_rad = 0.900000"))
    loaded = GelloCalibration.load(path)
    assert loaded.joint_signs == SIGNS
    assert np.allclose(loaded.joint_offsets_rad, OFFSETS, atol=1e-6)
    assert loaded.gripper_closed_rad == pytest.approx(0.9)
    q = loaded.joint_angles(_servo_angles(PANDA_HOME_RAD))
    assert np.allclose(q, PANDA_HOME_RAD, atol=1e-5)


def test_invalid_files_and_values(tmp_path):
    with pytest.raises(ValueError, match="signs"):
        GelloCalibration(joint_signs=(1, 2, 1, 1, 1, 1, 1))
    bad = tmp_path / "bad.toml"
    bad.write_text("[joints]\nids = [1]\n")
    with pytest.raises(ValueError, match="lacks the key"):
        GelloCalibration.load(bad)
    with pytest.raises(FileNotFoundError, match="gelloforce calibrate"):
        GelloCalibration.load(tmp_path / "missing.toml")
