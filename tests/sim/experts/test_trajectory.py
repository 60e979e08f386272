"""Poses, min-jerk timing, line/arc paths and joint moves (sim/experts/trajectory.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gelloforce.sim.experts.trajectory import (
    ArcPath,
    JointMotion,
    LinePath,
    Motion,
    Pose,
    axis_rotation,
    min_jerk,
)

angles = st.floats(-3.0, 3.0, allow_nan=False)


def _pose(yaw: float, x: float = 0.5) -> Pose:
    return Pose(np.array([x, 0.1, 0.9]), axis_rotation(np.array([0.0, 0.0, 1.0]), yaw))


def test_min_jerk_starts_and_ends_at_rest() -> None:
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0
    assert min_jerk(-1.0) == 0.0 and min_jerk(2.0) == 1.0
    h = 1e-4
    for s in (0.0 + h, 1.0 - h):  # velocity ~0 at both ends
        assert abs((min_jerk(s + h) - min_jerk(s - h)) / (2 * h)) < 1e-3
    assert min_jerk(0.5) == pytest.approx(0.5)


@given(angles, angles)
@settings(max_examples=30, deadline=None)
def test_line_path_hits_both_ends_and_rotations_stay_orthonormal(a: float, b: float) -> None:
    start, end = _pose(a, 0.4), _pose(b, 0.6)
    path = LinePath(start, end)
    for u, ref in ((0.0, start), (1.0, end)):
        dist, angle = path.at(u).distance_to(ref)
        assert dist < 1e-9 and angle < 1e-6
    mid = path.at(0.5).rot
    np.testing.assert_allclose(mid @ mid.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(mid) == pytest.approx(1.0)


@given(angles)
@settings(max_examples=30, deadline=None)
def test_arc_keeps_distance_to_axis_and_turns_orientation_with_it(angle: float) -> None:
    axis, point = np.array([0.0, 0.0, 1.0]), np.array([0.6, -0.1, 0.9])
    start = _pose(0.3)
    moved = ArcPath(start, axis, point, angle).at(1.0)
    radius = lambda p: np.linalg.norm((p - point)[:2])  # noqa: E731
    assert radius(moved.pos) == pytest.approx(radius(start.pos))
    assert moved.pos[2] == pytest.approx(start.pos[2])
    _, turned = start.distance_to(moved)
    assert turned == pytest.approx(abs(angle), abs=1e-6)


def test_motion_follows_its_time_law() -> None:
    motion = Motion(LinePath(_pose(0.0, 0.4), _pose(0.0, 0.6)), t0_s=1.0, duration_s=2.0)
    assert motion.pose_at(0.5).pos[0] == pytest.approx(0.4)
    assert motion.pose_at(2.0).pos[0] == pytest.approx(0.5)
    assert not motion.finished(2.9) and motion.finished(3.0)
    with pytest.raises(ValueError, match="duration_s"):
        Motion(motion.path, 0.0, 0.0)


def test_joint_motion_interpolates_in_joint_space() -> None:
    q0, q1 = np.zeros(7), np.linspace(0.1, 0.7, 7)
    move = JointMotion(q0, q1, t0_s=0.0, duration_s=1.0)
    np.testing.assert_allclose(move.q_at(0.5), 0.5 * q1)
    np.testing.assert_allclose(move.q_at(5.0), q1)
    with pytest.raises(ValueError):
        JointMotion(q0, q1, 0.0, -1.0)
