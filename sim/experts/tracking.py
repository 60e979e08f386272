"""Closing the loop around the operator hand: integral correction of the follower's lag.

The expert can only pull on GELLO through a soft spring (the simulated hand), and the
follower tracks GELLO through its own impedance; under load (a carried nut, a door's
damping, the force feedback pushing the leader back) the follower ends up short of the
plan. A person corrects that by looking at the robot and pushing a bit further; this
does the same with an integral on the joint error between the plan and the follower's
measured joints. The correction is clamped per joint so a blocked motion (a latched
door) never winds up into a collision-level torque, and it bleeds off whenever the
loop is disengaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gelloforce.control.follower.panda_constants import Q_MAX_RAD, Q_MIN_RAD


@dataclass(frozen=True)
class TrackingConfig:
    """Integral gain and clamps of :class:`JointTracker`."""

    integral_gain_per_s: float = 3.0
    """Fraction of the remaining joint error added to the hand target per second."""
    max_correction_rad: tuple[float, ...] = (0.04, 0.04, 0.04, 0.04, 0.08, 0.08, 0.12)
    """Per-joint clamp: 0.04 rad on the big joints is ~24 Nm of follower impedance torque,
    well under the loop's 60 Nm collision fault, and enough to carry or pull anything
    the tasks ask for."""

    def __post_init__(self) -> None:
        if not self.integral_gain_per_s >= 0.0:
            raise ValueError(f"integral_gain_per_s must be >= 0, got {self.integral_gain_per_s}")
        if len(self.max_correction_rad) != 7 or min(self.max_correction_rad) < 0.0:
            raise ValueError("max_correction_rad needs 7 non-negative entries")


class JointTracker:
    """Hand target = plan + clamped integral of (plan - follower)."""

    def __init__(self, config: TrackingConfig | None = None) -> None:
        self.config = config or TrackingConfig()
        self._limit = np.asarray(self.config.max_correction_rad, dtype=float)
        self.correction_rad = np.zeros(7)

    def reset(self) -> None:
        self.correction_rad = np.zeros(7)

    def update(
        self,
        q_plan_rad: np.ndarray,
        q_follower_rad: np.ndarray,
        engaged: bool,
        dt_s: float,
        frozen: bool = False,
    ) -> np.ndarray:
        """The hand target (7,) for this tick.

        ``frozen`` keeps the correction as it is: while the hand presses on a surface the
        plan lies inside it on purpose, and integrating that error would press ever
        harder (a force loop sets how deep the plan goes instead).
        """
        if engaged and frozen:
            pass
        elif engaged:
            error = np.asarray(q_plan_rad) - np.asarray(q_follower_rad)
            self.correction_rad = np.clip(
                self.correction_rad + self.config.integral_gain_per_s * dt_s * error,
                -self._limit,
                self._limit,
            )
        else:
            self.correction_rad *= 0.5
        return np.clip(q_plan_rad + self.correction_rad, Q_MIN_RAD, Q_MAX_RAD)
