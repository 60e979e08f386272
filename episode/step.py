"""One 50 Hz tick of a demonstration, as the recorder hands it to the episode writer."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, slots=True)
class EpisodeStep:
    """The state of leader and follower at one control tick.

    Joint vectors have ``dof`` entries (7 arm joints + 1 gripper = 8 for GELLO/Panda).
    ``tau_ext_nm`` holds only the measured arm joints (``effort_dof`` entries, 7 for the
    Panda); the writer pads it with zeros to ``dof`` because the ACT layout gives
    ``qpos``, ``qvel`` and ``effort`` the same width (the gripper has no torque sensor).
    """

    qpos: np.ndarray
    """Leader joint angles (rad) and gripper fraction (0 open .. 1 closed), (dof,)."""
    qvel: np.ndarray
    """Leader joint velocities (rad/s), (dof,)."""
    tau_ext_nm: np.ndarray
    """Follower external joint torques as the robot estimates them (Nm), (effort_dof,)."""
    action: np.ndarray
    """Leader joint targets sent to the follower this tick, (dof,)."""
    follower_qpos: np.ndarray
    """Follower joint angles (rad) and gripper, (dof,)."""
    follower_qvel: np.ndarray
    """Follower joint velocities (rad/s), (dof,)."""
    leader_present_current_ma: np.ndarray
    """Present Current read from each leader servo at the start of the tick (mA), (dof,)."""
    leader_goal_current_ma: np.ndarray
    """Goal current written to each leader servo this tick (mA), (dof,): the feedback."""
    leader_torque_nm: np.ndarray
    """Feedback torque tau_l applied to the leader (Nm), (dof,)."""
    timestamp_s: float
    """Time since the episode started (s)."""
    images: Mapping[str, np.ndarray] = field(default_factory=dict)
    """Camera name -> uint8 image (H, W, 3), one entry per camera of the writer."""
    tau_ext_true_nm: np.ndarray | None = None
    """Exact contact torques (simulation only), (effort_dof,); all steps or none."""
    env_state: np.ndarray | None = None
    """The task objects' state (simulation only, ``SimTask.env_state``), any fixed width;
    all steps or none."""
