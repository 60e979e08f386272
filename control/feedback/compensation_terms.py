"""The four leader compensation terms; each maps the leader's state to a joint torque (Nm).

They make the leader feel like nothing but the task: gravity holds it up, a dither below
breakaway hides the servos' stiction, a null-space spring keeps the redundant elbow in a
comfortable place without pushing the handle, and barriers keep the joints off their
limits. Each is scaled (``scale = 0`` turns it off) and returns a (7,) torque that the
leader driver converts to goal current with the servo's torque constant.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gelloforce.control.feedback.laws import damped_pinv_transpose
from gelloforce.control.leader_model import LeaderModel


@dataclass
class GravityTerm:
    """``scale * g(q)`` from the leader model: the arm holds its own weight."""

    model: LeaderModel
    scale: float = 1.0

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        return self.scale * self.model.gravity(q_rad)

    def reset(self) -> None:
        """Stateless."""


@dataclass
class StaticFrictionTerm:
    """Dither below breakaway at rest, model-based friction compensation in motion.

    At rest a joint needs the breakaway torque ``F_s`` before it moves. Adding
    ``± scale * F_s``, alternating every tick, never moves a joint by itself (each half
    stays below ``F_s``), but any push the hand adds in one direction breaks the joint
    free on the half-ticks that agree with it: the hand needs only ``(1 - scale) F_s``.

    Once a joint is seen moving faster than ``speed_rad_s`` (default: just under one LSB of
    Present Velocity), ``scale`` times the Stribeck friction at that speed,
    ``(F_c + (F_s - F_c) exp(-(w/v_s)^2)) sign(w)``, is added in the direction of motion
    instead, and kept for ``hold_ticks`` after the joint last read as moving. The hold is
    needed because the command acts one tick after the reading it came from: without it
    the sliding compensation would land on the tick the dither's other half had already
    stopped the joint, and a heavy joint would crawl forward one dither period at a time.
    ``scale`` stays below 1, so no term ever moves the arm by itself.
    """

    static_friction_nm: np.ndarray
    coulomb_friction_nm: np.ndarray
    scale: float = 0.8
    speed_rad_s: float = 0.02
    stribeck_speed_rad_s: float = 0.05
    hold_ticks: int = 3
    _phase: float = field(default=1.0, init=False)
    _direction: np.ndarray = field(init=False)
    _still_ticks: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.scale < 1.0:
            raise ValueError(
                f"friction scale must be in [0, 1) (below breakaway), got {self.scale}"
            )
        if self.speed_rad_s <= 0 or self.stribeck_speed_rad_s <= 0 or self.hold_ticks < 0:
            raise ValueError("speed_rad_s and stribeck_speed_rad_s must be > 0, hold_ticks >= 0")
        self.reset()

    def sliding_friction_nm(self, dq_rad_s: np.ndarray) -> np.ndarray:
        """The friction model's magnitude at speed ``dq`` (Nm, >= 0)."""
        drop = np.exp(-((np.asarray(dq_rad_s) / self.stribeck_speed_rad_s) ** 2))
        return (
            self.coulomb_friction_nm + (self.static_friction_nm - self.coulomb_friction_nm) * drop
        )

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        self._phase = -self._phase
        moving = np.abs(dq_rad_s) > self.speed_rad_s
        self._still_ticks = np.where(moving, 0, self._still_ticks + 1)
        self._direction = np.where(
            moving,
            np.sign(dq_rad_s),
            np.where(self._still_ticks > self.hold_ticks, 0.0, self._direction),
        )
        dither = self._phase * self.static_friction_nm
        sliding = self._direction * self.sliding_friction_nm(dq_rad_s)
        return self.scale * np.where(self._direction != 0, sliding, dither)

    def reset(self) -> None:
        self._phase = 1.0
        n = len(self.static_friction_nm)
        self._direction = np.zeros(n)
        self._still_ticks = np.zeros(n, dtype=int)


@dataclass
class NullSpaceTerm:
    """A joint spring toward ``rest_rad``, projected so that it exerts no force at the handle.

    GELLO for the Franka has seven joints for a six-dimensional handle pose, so the elbow
    can swing with the handle held still. The torque ``N^T (K (q_rest - q) - D dq)``, with
    ``N^T = I - J^T J^{+T}`` from the handle Jacobian (damped pseudo-inverse), moves only
    that self-motion: ``J^{+T}`` of it is zero, the hand feels nothing of it.
    """

    model: LeaderModel
    rest_rad: np.ndarray
    stiffness_nm_per_rad: float = 0.05
    damping_nms_per_rad: float = 0.005
    scale: float = 1.0
    damping: float = 0.01

    def project(self, q_rad: np.ndarray, tau_nm: np.ndarray) -> np.ndarray:
        """``N^T tau`` at ``q``: ``tau`` minus the part that a handle wrench explains."""
        jac = self.model.handle_jacobian(q_rad)
        return tau_nm - jac.T @ damped_pinv_transpose(jac, tau_nm, self.damping)

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        spring = self.stiffness_nm_per_rad * (self.rest_rad - q_rad)
        spring -= self.damping_nms_per_rad * dq_rad_s
        return self.scale * self.project(q_rad, spring)

    def reset(self) -> None:
        """Stateless."""


@dataclass
class JointLimitBarrier:
    """Springs that push each joint out of a band of ``margin_rad`` inside its limits.

    Zero outside the band, rising linearly to ``stiffness * margin`` at the limit, so the
    torque is continuous; damping acts only on motion toward the nearer limit inside the
    band, so the joint is slowed on the way in without a bounce on the way out. Stiffness
    and damping are per joint: a sampled spring is only stable up to a stiffness set by the
    joint's inertia and the tick (see ``compensation.sampled_gain_limits``).
    """

    lower_rad: np.ndarray
    upper_rad: np.ndarray
    margin_rad: float = 0.2
    stiffness_nm_per_rad: np.ndarray | float = 2.5
    damping_nms_per_rad: np.ndarray | float = 0.05
    scale: float = 1.0

    def __post_init__(self) -> None:
        n = len(self.lower_rad)
        self.stiffness_nm_per_rad = np.broadcast_to(
            np.asarray(self.stiffness_nm_per_rad, float), (n,)
        ).copy()
        self.damping_nms_per_rad = np.broadcast_to(
            np.asarray(self.damping_nms_per_rad, float), (n,)
        ).copy()
        if (
            self.margin_rad <= 0
            or np.any(self.stiffness_nm_per_rad < 0)
            or np.any(self.damping_nms_per_rad < 0)
        ):
            raise ValueError("margin_rad must be > 0, stiffness and damping >= 0")
        if np.any(self.upper_rad - self.lower_rad <= 2 * self.margin_rad):
            raise ValueError("margin_rad leaves no free range between the limits")

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        into_lower = np.maximum(self.margin_rad - (q_rad - self.lower_rad), 0.0)
        into_upper = np.maximum(self.margin_rad - (self.upper_rad - q_rad), 0.0)
        tau = self.stiffness_nm_per_rad * (into_lower - into_upper)
        approaching = ((into_lower > 0) & (dq_rad_s < 0)) | ((into_upper > 0) & (dq_rad_s > 0))
        tau -= np.where(approaching, self.damping_nms_per_rad * dq_rad_s, 0.0)
        return self.scale * tau

    def reset(self) -> None:
        """Stateless."""
