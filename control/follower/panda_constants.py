"""Franka Panda (FER) joint limits, default impedance gains and the home pose.

Values from Franka's "Robot and interface specifications" (FCI docs) and libfranka's
``joint_impedance_control`` example; the URDF in example-robot-data carries the same
position/velocity/effort limits. The FR3 has slightly different position limits, but
the real FR3 enforces its own limits, so these are used for clipping targets only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

DOF = 7
"""Arm joints (the gripper is handled separately)."""

ARM_JOINT_NAMES: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, DOF + 1))
FINGER_JOINT_NAMES: tuple[str, str] = ("panda_finger_joint1", "panda_finger_joint2")

Q_MIN_RAD = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX_RAD = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
DQ_MAX_RAD_S = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
TAU_MAX_NM = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

STIFFNESS_NM_RAD = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
"""libfranka joint impedance example ``k_gains``."""
DAMPING_NMS_RAD = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])
"""libfranka joint impedance example ``d_gains``."""

HOME_Q_RAD = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
"""Franka's "ready" pose (the one ``panda.move_to_start()`` goes to)."""

FINGER_OPEN_M = 0.04
"""Each finger travels 0..0.04 m; the gripper is open at 0.04 (80 mm between fingers)."""

for _name, _arr in (
    ("Q_MIN_RAD", Q_MIN_RAD),
    ("Q_MAX_RAD", Q_MAX_RAD),
    ("DQ_MAX_RAD_S", DQ_MAX_RAD_S),
    ("TAU_MAX_NM", TAU_MAX_NM),
    ("STIFFNESS_NM_RAD", STIFFNESS_NM_RAD),
    ("DAMPING_NMS_RAD", DAMPING_NMS_RAD),
    ("HOME_Q_RAD", HOME_Q_RAD),
):
    _arr.setflags(write=False)  # shared module constants must not be mutated by callers


def clip_to_joint_limits(q_rad: np.ndarray, margin_rad: float = 0.0) -> np.ndarray:
    """Clip joint angles into [q_min + margin, q_max - margin]."""
    return np.clip(q_rad, Q_MIN_RAD + margin_rad, Q_MAX_RAD - margin_rad)


def validate_joint_vector(
    name: str, value: np.ndarray | Sequence[float], dof: int = DOF
) -> np.ndarray:
    """Return ``value`` as a float (dof,) array or raise ValueError naming ``name``.

    Bad commands must fail loudly before they reach a motor: NaN, wrong length.
    """
    arr = np.asarray(value, dtype=float)
    if arr.shape != (dof,):
        raise ValueError(f"{name} must have shape ({dof},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr
