"""The three feedback laws: ``none`` (original GELLO), ``fp`` (paper eq. 2), ``fp_jacobian``.

They are looked up by name in :mod:`gelloforce.control.feedback.registry`.

``fp`` feeds each follower joint's external torque straight back to the same leader
joint. That is exact only if leader and follower have the same kinematics and size;
GELLO is a scaled-down Panda, so the same Cartesian force needs less joint torque on
the leader. ``fp_jacobian`` does what the paper describes but did not implement: recover
the end-effector wrench from ``tau_ext`` through the follower Jacobian (damped
pseudo-inverse, robust near singularities), scale the linear force by the leader/follower
size ratio, keep the moment, and map back with the leader Jacobian, so the operator feels
the force in the task's own direction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

JacobianFn = Callable[[np.ndarray], np.ndarray]
"""q (7,) -> world-aligned end-effector Jacobian (6, 7): linear rows, then angular rows."""


class FeedbackLaw(Protocol):
    """Maps follower external torque to a raw leader joint torque (before conditioning)."""

    name: str
    k_f: float

    def leader_torque(
        self, tau_ext_nm: np.ndarray, q_leader_rad: np.ndarray, q_follower_rad: np.ndarray
    ) -> np.ndarray: ...


@dataclass
class NoFeedback:
    """The original GELLO: the operator feels nothing of the follower."""

    k_f: float = 0.0
    name: str = "none"

    def leader_torque(
        self, tau_ext_nm: np.ndarray, q_leader_rad: np.ndarray, q_follower_rad: np.ndarray
    ) -> np.ndarray:
        return np.zeros_like(np.asarray(tau_ext_nm, dtype=float))


@dataclass
class ForcePositionFeedback:
    """The paper's eq. 2: ``tau_l = -k_f * tau_ext``, joint by joint.

    ``tau_ext`` is the torque the follower applies to the environment, so the reaction
    the operator should feel is its negative.
    """

    k_f: float = 0.05
    name: str = "fp"

    def __post_init__(self) -> None:
        if self.k_f < 0:
            raise ValueError(f"k_f must be >= 0, got {self.k_f}")

    def leader_torque(
        self, tau_ext_nm: np.ndarray, q_leader_rad: np.ndarray, q_follower_rad: np.ndarray
    ) -> np.ndarray:
        return -self.k_f * np.asarray(tau_ext_nm, dtype=float)


def damped_pinv_transpose(jacobian: np.ndarray, tau: np.ndarray, damping: float) -> np.ndarray:
    """Wrench ``F`` with ``J^T F ≈ tau``: ``F = (J J^T + λ² I)^-1 J tau``.

    The damped least-squares form stays bounded near singularities, where the plain
    pseudo-inverse would turn tiny joint-torque noise into enormous phantom forces.
    """
    jjt = jacobian @ jacobian.T
    return np.linalg.solve(jjt + damping**2 * np.eye(jjt.shape[0]), jacobian @ tau)


@dataclass
class JacobianForcePositionFeedback:
    """Cartesian force reflection through both arms' Jacobians.

    Args:
        follower_jacobian: q -> (6, 7) Jacobian of the follower.
        leader_jacobian: q -> (6, 7) Jacobian of the leader (GELLO: the Panda's, with the
            linear rows scaled by ``length_scale``).
        length_scale: leader size / follower size. A wrench (f, m) on the follower becomes
            (length_scale * f, m) on the leader, so that the leader's joint torques scale
            like ``fp``'s for a pure force and the operator feels the same direction.
        damping: λ of the damped pseudo-inverse (m or rad units of J).
    """

    follower_jacobian: JacobianFn
    leader_jacobian: JacobianFn
    k_f: float = 0.05
    length_scale: float = 1.0
    damping: float = 0.05
    name: str = "fp_jacobian"

    def __post_init__(self) -> None:
        if self.k_f < 0 or self.length_scale <= 0 or self.damping < 0:
            raise ValueError("k_f and damping must be >= 0 and length_scale > 0")

    def wrench(self, tau_ext_nm: np.ndarray, q_follower_rad: np.ndarray) -> np.ndarray:
        """Follower end-effector wrench (6,) [f; m] explaining ``tau_ext``."""
        j_f = self.follower_jacobian(np.asarray(q_follower_rad, dtype=float))
        return damped_pinv_transpose(j_f, np.asarray(tau_ext_nm, dtype=float), self.damping)

    def leader_torque(
        self, tau_ext_nm: np.ndarray, q_leader_rad: np.ndarray, q_follower_rad: np.ndarray
    ) -> np.ndarray:
        wrench = self.wrench(tau_ext_nm, q_follower_rad)
        scaled = np.concatenate([self.length_scale * wrench[:3], wrench[3:]])
        j_l = self.leader_jacobian(np.asarray(q_leader_rad, dtype=float))
        return -self.k_f * (j_l.T @ scaled)
