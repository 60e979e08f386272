"""A simulated operator's hand: a saturated spring-damper pulling the leader's joints to a target.

A person holding a GELLO is compliant: they lead the arm toward where they want it and
yield to the force feedback pushing back. A joint-space spring-damper with a torque limit
is the smallest model with both properties, and the quantities that matter for comparing
feedback laws fall out of it directly: the hand's position error (how far the feedback
pushed the hand off its intent) and the torque the hand has to exert.

The target is set by whoever plays the operator: a scripted expert, the viewer's drag
gizmo, or a test. ``enabled = False`` is the hand letting go (no torque at all).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Arm joints driven by the hand; the gripper trigger is one more axis after them.
N_ARM_JOINTS = 7


def _per_axis(value: float | tuple[float, ...], n: int, name: str) -> np.ndarray:
    array = (
        np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if array.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have {n} entries, got shape {array.shape}")
    if np.any(array < 0) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite and non-negative")
    return array


@dataclass(frozen=True)
class OperatorHandConfig:
    """Hand impedance; scalars apply to all 8 axes (7 joints + trigger), tuples per axis."""

    stiffness_nm_per_rad: float | tuple[float, ...] = 2.0
    damping_nms_per_rad: float | tuple[float, ...] = 0.03
    #: Largest torque the hand exerts per axis (Nm).
    torque_limit_nm: float | tuple[float, ...] = 1.0
    #: Trigger angle (rad, joint coordinates) at gripper fraction 0 (open) and 1 (closed).
    gripper_open_rad: float = 0.0
    gripper_closed_rad: float = 0.9

    def __post_init__(self) -> None:
        n = N_ARM_JOINTS + 1
        _per_axis(self.stiffness_nm_per_rad, n, "stiffness_nm_per_rad")
        _per_axis(self.damping_nms_per_rad, n, "damping_nms_per_rad")
        _per_axis(self.torque_limit_nm, n, "torque_limit_nm")
        if self.gripper_open_rad == self.gripper_closed_rad:
            raise ValueError("gripper_open_rad and gripper_closed_rad must differ")


class OperatorHand:
    """Spring-damper from the joints to a target; call it as an external torque source."""

    def __init__(
        self,
        config: OperatorHandConfig | None = None,
        initial_q_rad: np.ndarray | None = None,
        initial_gripper: float = 0.0,
    ) -> None:
        self.config = config or OperatorHandConfig()
        n = N_ARM_JOINTS + 1
        self._k = _per_axis(self.config.stiffness_nm_per_rad, n, "stiffness_nm_per_rad")
        self._d = _per_axis(self.config.damping_nms_per_rad, n, "damping_nms_per_rad")
        self._limit = _per_axis(self.config.torque_limit_nm, n, "torque_limit_nm")
        self._neg_limit = -self._limit
        #: False = the hand has let go.
        self.enabled = True
        self._target = np.zeros(n)
        self._gripper = 0.0
        self.set_target(
            np.zeros(N_ARM_JOINTS) if initial_q_rad is None else initial_q_rad, initial_gripper
        )
        #: Torque the hand applied to each axis at the last evaluation (Nm), shape (8,).
        self.applied_torque_nm = np.zeros(n)
        #: target - q at the last evaluation (rad), shape (8,).
        self.position_error_rad = np.zeros(n)

    def set_target(
        self, q_rad: np.ndarray | tuple[float, ...], gripper: float | None = None
    ) -> None:
        """Where the hand wants the arm: 7 joint angles (rad) and the trigger fraction 0..1."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (N_ARM_JOINTS,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_rad must be {N_ARM_JOINTS} finite joint angles, got {q!r}")
        if gripper is not None:
            if not 0.0 <= gripper <= 1.0:
                raise ValueError(f"gripper must be in [0, 1], got {gripper}")
            self._gripper = float(gripper)
        c = self.config
        self._target = np.append(
            q, c.gripper_open_rad + self._gripper * (c.gripper_closed_rad - c.gripper_open_rad)
        )

    @property
    def target_q_rad(self) -> np.ndarray:
        """Arm target (7,), rad."""
        return self._target[:N_ARM_JOINTS].copy()

    @property
    def target_gripper(self) -> float:
        return self._gripper

    @property
    def target_axes_rad(self) -> np.ndarray:
        """All 8 axis targets (7 joints + trigger angle), rad."""
        return self._target.copy()

    @property
    def felt_torque_nm(self) -> np.ndarray:
        """Reaction torque on the hand (8,): what a person would feel, opposite to applied."""
        return -self.applied_torque_nm

    def __call__(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """Torque (8,) the hand exerts on the joints at state ``(q, dq)``."""
        error = self._target - q_rad
        self.position_error_rad = error
        if not self.enabled:
            self.applied_torque_nm = np.zeros_like(error)
        else:
            # np.minimum/np.maximum: np.clip's Python wrapper costs more than the clip
            # itself, and the virtual GELLO's physics calls this every sub-step.
            torque = self._k * error - self._d * dq_rad_s
            self.applied_torque_nm = np.minimum(np.maximum(torque, self._neg_limit), self._limit)
        return self.applied_torque_nm
