"""What a policy sees at one query, as plain arrays: the seam between whatever renders
and reads the rig (:class:`learning.policy_leader.PolicyLeader`) and the network
(:meth:`learning.policy.ACTPolicy.predict_chunks`). Kept free of torch so the control
side can import it without the training stack."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Observation"]


@dataclass(frozen=True)
class Observation:
    """One query's inputs in raw units: as :meth:`learning.policy.ACTPolicy.act` takes them.

    Attributes:
        qpos: the state the policy was trained on (joints + gripper), (state_dim,).
        images: camera name -> uint8 (H, W, 3) at the size the policy was trained on.
        effort: ``tau_ext`` (Nm) for position+force policies, else None.
        env_state: the task objects' state, for the diagnostic learner only.
    """

    qpos: np.ndarray
    images: Mapping[str, np.ndarray]
    effort: np.ndarray | None = None
    env_state: np.ndarray | None = None
