"""Damped least-squares inverse kinematics of the Panda's TCP on the Pinocchio model.

The experts re-solve every tick for a target that moves a few millimetres, warm-started
from the previous solution, so a handful of iterations suffice and the joint path stays
continuous (a solver restarted from home could jump to another branch between ticks).
Three things keep the solution usable on the real arm's joint ranges:

- the step is weighted per joint by its distance to the limit it is moving toward, so a
  joint near a stop hands the motion to the others instead of being clipped;
- the nullspace of the task pulls toward a rest posture (the Panda's ready pose: elbow
  up, wrist centred), which resolves the seventh degree of freedom the same way in every
  episode;
- the result is clipped into the limits minus a margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gelloforce.control.dynamics import PandaDynamics
from gelloforce.control.follower.panda_constants import HOME_Q_RAD, Q_MAX_RAD, Q_MIN_RAD

TCP_FRAME = "panda_hand_tcp"


@dataclass(frozen=True)
class IkConfig:
    """Solver settings (lengths in m, angles in rad)."""

    damping: float = 0.02
    """Levenberg-Marquardt damping lambda; the step solves (J W J^T + lambda^2 I)."""
    max_iterations: int = 30
    position_tolerance_m: float = 1e-4
    rotation_tolerance_rad: float = 1e-3
    max_step_rad: float = 0.1
    """Largest change of any joint per iteration (keeps the linearisation honest)."""
    nullspace_gain: float = 0.05
    """Fraction of the posture error removed per iteration inside the task's nullspace."""
    limit_margin_rad: float = 0.05
    """Solutions stay this far inside the joint limits."""
    limit_zone_rad: float = 0.3
    """Within this distance of a limit a joint's weight falls linearly (moving toward it)."""

    def __post_init__(self) -> None:
        if not self.damping > 0.0:
            raise ValueError(f"damping must be > 0, got {self.damping}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        for name in (
            "position_tolerance_m",
            "rotation_tolerance_rad",
            "max_step_rad",
            "limit_zone_rad",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.nullspace_gain <= 1.0:
            raise ValueError(f"nullspace_gain must be in [0, 1], got {self.nullspace_gain}")
        if not 0.0 <= self.limit_margin_rad < 0.5:
            raise ValueError(f"limit_margin_rad must be in [0, 0.5), got {self.limit_margin_rad}")


@dataclass(frozen=True)
class IkResult:
    """A solution and how good it is."""

    q_rad: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int

    def converged(self, position_tolerance_m: float, rotation_tolerance_rad: float) -> bool:
        return (
            self.position_error_m <= position_tolerance_m
            and self.rotation_error_rad <= rotation_tolerance_rad
        )


def rotation_error(r_target: np.ndarray, r_current: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) rotating ``r_current`` onto ``r_target``, in the base frame."""
    import pinocchio as pin

    return np.asarray(pin.log3(r_target @ r_current.T), dtype=float)


class DlsIk:
    """Pose IK of one frame of :class:`PandaDynamics` (poses in the robot base frame)."""

    def __init__(
        self,
        dynamics: PandaDynamics,
        frame: str = TCP_FRAME,
        config: IkConfig | None = None,
        q_rest_rad: np.ndarray | None = None,
    ) -> None:
        self.dynamics = dynamics
        self.frame = frame
        dynamics.frame_id(frame)  # fail now, with the list of frames, on a typo
        self.config = config or IkConfig()
        self.q_rest_rad = np.array(HOME_Q_RAD if q_rest_rad is None else q_rest_rad, dtype=float)
        m = self.config.limit_margin_rad
        self._q_low = Q_MIN_RAD + m
        self._q_high = Q_MAX_RAD - m

    def pose(self, q_rad: np.ndarray) -> np.ndarray:
        """T_base_frame (4, 4) at ``q_rad``."""
        return self.dynamics.forward_kinematics(q_rad, self.frame)

    def _weights(self, q: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Per-joint weight in (0.02, 1]: small for a joint pushed toward a nearby limit."""
        zone = self.config.limit_zone_rad
        room = np.where(direction >= 0.0, self._q_high - q, q - self._q_low)
        return np.clip(room / zone, 0.02, 1.0)

    def solve(self, T_base_target: np.ndarray, q_seed_rad: np.ndarray) -> IkResult:
        """Joint angles placing the frame at ``T_base_target`` (4, 4), starting at the seed.

        Always returns the best iterate, inside the joint limits; check the errors (or
        ``converged``) before trusting an unreachable target's answer.
        """
        cfg = self.config
        p_target = T_base_target[:3, 3]
        r_target = T_base_target[:3, :3]
        q = np.clip(np.asarray(q_seed_rad, dtype=float), self._q_low, self._q_high)
        eye6 = np.eye(6)
        err_p = err_r = np.inf
        iterations = 0
        for iterations in range(1, cfg.max_iterations + 1):  # noqa: B007 (reported)
            current = self.pose(q)
            e = np.concatenate(
                [p_target - current[:3, 3], rotation_error(r_target, current[:3, :3])]
            )
            err_p, err_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if err_p <= cfg.position_tolerance_m and err_r <= cfg.rotation_tolerance_rad:
                break
            jac = self.dynamics.jacobian(q, self.frame)  # (6, 7)
            # First pass unweighted to learn where each joint wants to go, then weight.
            jjt = jac @ jac.T + cfg.damping**2 * eye6
            dq0 = jac.T @ np.linalg.solve(jjt, e)
            w = self._weights(q, dq0)
            jw = jac * w  # J W, (6, 7)
            jwjt = jw @ jac.T + cfg.damping**2 * eye6
            pinv = w[:, None] * (jac.T @ np.linalg.inv(jwjt))  # W J^T (J W J^T + l^2 I)^-1
            dq = pinv @ e
            posture = cfg.nullspace_gain * (self.q_rest_rad - q)
            dq += posture - pinv @ (jac @ posture)
            biggest = float(np.max(np.abs(dq)))
            if biggest > cfg.max_step_rad:
                dq *= cfg.max_step_rad / biggest
            q = np.clip(q + dq, self._q_low, self._q_high)
        else:
            current = self.pose(q)
            err_p = float(np.linalg.norm(p_target - current[:3, 3]))
            err_r = float(np.linalg.norm(rotation_error(r_target, current[:3, :3])))
        return IkResult(
            q_rad=q, position_error_m=err_p, rotation_error_rad=err_r, iterations=iterations
        )
