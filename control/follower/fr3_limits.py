"""The FR3's FCI limits, in one place, and the share of them gelloforce commands.

Values from Franka's "Robot and interface specifications" for the FR3 (FCI
documentation) as they appear in the FR3 URDF of ``franka_description`` (joint
``<limit>`` and ``<position_based_velocity_limits>``) and in libfranka's
``rate_limiting.h`` (acceleration, jerk, torque rate). The robot aborts a motion with a
reflex when a command breaks one of them (e.g. ``controller_torque_discontinuity`` for
the torque rate), so the FR3 follower stays a fixed fraction inside each of them by
construction (``SHARE``): a command that obeys these can never trip the check.
"""

from __future__ import annotations

import numpy as np

DOF = 7
CONTROL_PERIOD_S = 1e-3
"""The FCI's command cycle."""

Q_MIN_RAD = np.array([-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196])
Q_MAX_RAD = np.array([2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196])
DQ_MAX_RAD_S = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
"""Nominal joint velocity limits; near a position limit the envelope below is tighter."""
VELOCITY_OFFSET_RAD_S = np.array([0.30, 0.20, 0.20, 0.30, 0.35, 0.35, 0.35])
DECELERATION_RAD_S2 = np.array([6.0, 2.585, 3.5, 4.0, 17.0, 5.5, 17.0])
"""Position-based velocity envelope: towards a limit, |dq| <= -offset + sqrt(2 dec d),
d the distance left to that limit (the FR3 must be able to stop before it)."""
DDQ_MAX_RAD_S2 = np.full(DOF, 10.0)
DDDQ_MAX_RAD_S3 = np.full(DOF, 5000.0)
TAU_MAX_NM = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
DTAU_MAX_NM_S = np.full(DOF, 1000.0)
"""Commanded torque rate (``controller_torque_discontinuity`` above it)."""

SHARE = {
    "velocity": 0.8,
    "acceleration": 0.5,
    "jerk": 0.5,
    "torque": 0.95,
    "torque_rate": 0.9,
}
"""Fraction of each limit the follower's set-point and torque command may use: margin for
the robot's own differencing, rounding and a lost packet."""

POSITION_MARGIN_RAD = 0.02
"""The set-point stays this far inside the joint range."""

for _arr in (
    Q_MIN_RAD,
    Q_MAX_RAD,
    DQ_MAX_RAD_S,
    VELOCITY_OFFSET_RAD_S,
    DECELERATION_RAD_S2,
    DDQ_MAX_RAD_S2,
    DDDQ_MAX_RAD_S3,
    TAU_MAX_NM,
    DTAU_MAX_NM_S,
):
    _arr.setflags(write=False)


def velocity_bounds(q_rad: np.ndarray, share: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest joint velocity allowed at ``q_rad`` (the position-based envelope).

    Returns ``(lower <= 0, upper >= 0)``: at a limit the velocity towards it is zero, so
    the set-point can stop there but never cross it.
    """
    to_upper = np.maximum(Q_MAX_RAD - q_rad, 0.0)
    to_lower = np.maximum(q_rad - Q_MIN_RAD, 0.0)
    cap = DQ_MAX_RAD_S * share
    upper = np.clip(-VELOCITY_OFFSET_RAD_S + np.sqrt(2.0 * DECELERATION_RAD_S2 * to_upper), 0, cap)
    lower = -np.clip(-VELOCITY_OFFSET_RAD_S + np.sqrt(2.0 * DECELERATION_RAD_S2 * to_lower), 0, cap)
    return lower * share, upper * share


def clip_to_joint_limits(q_rad: np.ndarray, margin_rad: float = POSITION_MARGIN_RAD) -> np.ndarray:
    """Clip joint angles into the FR3's range, ``margin_rad`` inside it."""
    return np.clip(q_rad, Q_MIN_RAD + margin_rad, Q_MAX_RAD - margin_rad)
