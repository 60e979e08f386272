"""Leader compensation: ``tau_l = -k_f tau_ext + compensation``, one torque per tick.

The feedback laws keep their meaning; what this adds is the leader's own physics undone
(gravity, stiction) and two comforts (null-space posture, joint-limit barriers), each a
term in :mod:`gelloforce.control.feedback.compensation_terms`. The loop adds the sum to
the conditioned (and passivity-guarded) feedback and clips the total to the leader's
torque limit, the saturation every law shares. The passivity observer sees only the
feedback: compensation is not part of the teleoperation port, and gravity compensation
in particular does work against gravity, which the observer would misread as injected
energy.

Which model: the identified one when the calibration file has a ``[dynamics]`` table
(``gelloforce calibrate --dynamics``), otherwise the documented estimates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.feedback.compensation_terms import (
    GravityTerm,
    JointLimitBarrier,
    NullSpaceTerm,
    StaticFrictionTerm,
)
from gelloforce.control.leader_model import N_LINKS, LeaderModel

#: A spring ``k`` sampled every ``T`` with a tick of delay, on a joint of inertia ``I``, rings
#: or goes unstable as ``k T^2 / I`` approaches 1; below this fraction it stays well damped.
#: The same margin bounds a sampled damper's ``b T / I``.
SAMPLED_GAIN_MARGIN = 0.5

#: Breakaway and sliding friction of a backdriven XL330-M288 (Nm): estimates, the same
#: numbers the virtual GELLO's physics uses by default; see docs/control.md.
XL330_STATIC_FRICTION_NM = 0.02
XL330_COULOMB_FRICTION_NM = 0.012


class CompensationTerm(Protocol):
    scale: float

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray: ...
    def reset(self) -> None: ...


@dataclass
class CompensationConfig:
    """Which terms to add and how strongly; a scale of 0 leaves a term out."""

    #: Fraction of the model's g(q) applied (1 = weightless if the model is right).
    gravity_scale: float = 1.0
    #: Dither amplitude as a fraction of breakaway, in [0, 1).
    friction_scale: float = 0.8
    #: Null-space posture regulation (off by default: it moves the elbow on its own).
    null_space_scale: float = 0.0
    #: Joint-limit barriers.
    limit_scale: float = 1.0
    static_friction_nm: tuple[float, ...] = (XL330_STATIC_FRICTION_NM,) * N_LINKS
    coulomb_friction_nm: tuple[float, ...] = (XL330_COULOMB_FRICTION_NM,) * N_LINKS
    #: Below this joint speed the friction term dithers, above it cancels sliding friction
    #: (about one LSB of an XL330's Present Velocity, 0.024 rad/s).
    friction_speed_rad_s: float = 0.02
    #: Speed over which friction falls from breakaway to Coulomb (rad/s).
    stribeck_speed_rad_s: float = 0.05
    null_space_rest_rad: tuple[float, ...] = PANDA_HOME_RAD
    null_space_stiffness_nm_per_rad: float = 0.05
    limit_margin_rad: float = 0.2
    #: Barrier stiffness and damping, capped per joint by what the tick allows.
    limit_stiffness_nm_per_rad: float = 2.5
    limit_damping_nms_per_rad: float = 0.05

    def __post_init__(self) -> None:
        scales = (self.gravity_scale, self.null_space_scale, self.limit_scale)
        if any(not np.isfinite(s) or s < 0 or s > 2 for s in scales):
            raise ValueError("gravity, null-space and limit scales must be in [0, 2]")
        if not 0 <= self.friction_scale < 1:
            raise ValueError("friction_scale must be in [0, 1): the dither stays below breakaway")
        for name in ("static_friction_nm", "coulomb_friction_nm", "null_space_rest_rad"):
            if len(getattr(self, name)) != N_LINKS:
                raise ValueError(f"{name} needs {N_LINKS} values")


@dataclass
class LeaderCompensation:
    """The enabled terms over one leader model; ``torque_nm`` is called once per tick."""

    config: CompensationConfig
    model: LeaderModel
    #: The loop's tick (s): bounds the barrier gains that stay stable (sampled_gain_limits).
    period_s: float = 0.02
    terms: dict[str, CompensationTerm] = field(init=False)
    #: Each term's torque at the last call (Nm, (7,) each): what telemetry can show.
    last_nm: dict[str, np.ndarray] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        c, m = self.config, self.model
        k_max, b_max = sampled_gain_limits(m, self.period_s)
        candidates: dict[str, CompensationTerm] = {
            "gravity": GravityTerm(m, c.gravity_scale),
            "friction": StaticFrictionTerm(
                np.asarray(c.static_friction_nm, float),
                np.asarray(c.coulomb_friction_nm, float),
                c.friction_scale,
                c.friction_speed_rad_s,
                c.stribeck_speed_rad_s,
            ),
            "null_space": NullSpaceTerm(
                m,
                np.asarray(c.null_space_rest_rad, float),
                c.null_space_stiffness_nm_per_rad,
                scale=c.null_space_scale,
            ),
            "limits": JointLimitBarrier(
                m.lower_limit_rad,
                m.upper_limit_rad,
                c.limit_margin_rad,
                np.minimum(c.limit_stiffness_nm_per_rad, k_max),
                np.minimum(c.limit_damping_nms_per_rad, b_max),
                scale=c.limit_scale,
            ),
        }
        self.terms = {name: term for name, term in candidates.items() if term.scale > 0}

    def torque_nm(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """Sum of the enabled terms (7,) Nm at the leader state ``(q, dq)``."""
        total = np.zeros(N_LINKS)
        for name, term in self.terms.items():
            tau = term.torque_nm(q_rad, dq_rad_s)
            self.last_nm[name] = tau
            total += tau
        return total

    def add_to(
        self,
        tau_feedback_nm: np.ndarray,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        saturation_nm: np.ndarray,
    ) -> np.ndarray:
        """Feedback plus compensation, clipped to the leader's shared saturation."""
        total = np.asarray(tau_feedback_nm, float) + self.torque_nm(q_rad, dq_rad_s)
        return np.clip(total, -saturation_nm, saturation_nm)

    def reset(self) -> None:
        for term in self.terms.values():
            term.reset()
        self.last_nm.clear()


def sampled_gain_limits(
    model: LeaderModel, period_s: float, n_poses: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Largest stable stiffness (Nm/rad) and damping (Nm s/rad) per joint at tick ``period_s``.

    The joint's own inertia ``M_jj`` is the smallest over a fixed set of poses (the armature
    bounds it from below), so the cap holds wherever the arm is. At 50 Hz the light wrist
    joints allow well under 1 Nm/rad: their barriers are soft unless the loop runs faster.
    """
    if period_s <= 0:
        raise ValueError("period_s must be > 0")
    rng = np.random.default_rng(0)
    poses = rng.uniform(model.lower_limit_rad, model.upper_limit_rad, (n_poses, N_LINKS))
    inertia = np.min([np.diag(model.mass_matrix(q)) for q in poses], axis=0)
    return (
        SAMPLED_GAIN_MARGIN * inertia / period_s**2,
        SAMPLED_GAIN_MARGIN * inertia / period_s,
    )


def leader_model_for(calibration: object | None) -> LeaderModel:
    """The identified model if ``calibration`` carries gravity parameters, else the estimate."""
    params = getattr(calibration, "gravity_parameters", None)
    model = LeaderModel()
    return model if params is None else model.with_gravity_parameters(np.asarray(params))


def build_compensation(
    config: CompensationConfig | None = None,
    calibration: object | None = None,
    period_s: float = 0.02,
) -> LeaderCompensation:
    """Compensation for a leader with ``calibration`` (its ``[dynamics]``, when present)."""
    return LeaderCompensation(
        config or CompensationConfig(), leader_model_for(calibration), period_s
    )
