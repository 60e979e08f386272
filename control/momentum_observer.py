"""Generalised-momentum observer for external joint torques (De Luca et al., 2003/2006).

With p = M(q) dq the robot's generalised momentum, the rigid-body dynamics
M ddq + C dq + g = tau + tau_env give dp/dt = tau + C^T dq - g + tau_env
(using dM/dt = C + C^T). The residual

    r = K_O (p - p0 - integral(tau + C^T dq - g + r) dt)

obeys dr/dt = K_O (tau_env - r): a first-order low-pass of the torque the environment
applies to the joints, with no joint acceleration needed. This is the estimator behind
Franka's ``tau_ext_hat_*``; we return it in Franka's convention, the torque the *robot*
applies to the environment, i.e. ``-r`` (libfranka#26: pulling the hand along +z reads
negative z force).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np


class MomentumTerms(NamedTuple):
    """The rigid-body terms of one observer update, all at the same (q, dq)."""

    momentum: np.ndarray
    """p = M(q) dq: the generalised momentum."""
    coriolis_t_dq: np.ndarray
    """C(q, dq)^T dq: with dM/dt = C + C^T, the Coriolis part of dp/dt."""
    gravity: np.ndarray
    """g(q)."""


class RigidBodyModel(Protocol):
    """What the observer needs from a dynamics model (e.g. control.dynamics.PandaDynamics).

    A model may also offer ``momentum_terms(q, dq) -> MomentumTerms`` (PandaDynamics
    does): the observer then uses that one call instead of the three below.
    """

    def mass_matrix(self, q_rad: np.ndarray) -> np.ndarray: ...
    def coriolis(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray: ...
    def gravity(self, q_rad: np.ndarray) -> np.ndarray: ...


def momentum_terms_of(
    model: RigidBodyModel, q_rad: np.ndarray, dq_rad_s: np.ndarray
) -> MomentumTerms:
    """The observer's terms from the three protocol methods (for models without
    ``momentum_terms``)."""
    return MomentumTerms(
        model.mass_matrix(q_rad) @ dq_rad_s,
        model.coriolis(q_rad, dq_rad_s).T @ dq_rad_s,
        model.gravity(q_rad),
    )


def terms_function(model: RigidBodyModel) -> Callable[[np.ndarray, np.ndarray], MomentumTerms]:
    """``model.momentum_terms`` where the model has it, else the generic three calls."""
    own = getattr(model, "momentum_terms", None)
    if callable(own):
        return own
    return lambda q_rad, dq_rad_s: momentum_terms_of(model, q_rad, dq_rad_s)


@dataclass(frozen=True)
class MomentumObserverConfig:
    """Observer settings."""

    gain_per_s: float | tuple[float, ...] = 50.0
    """K_O: the estimate's bandwidth (rad/s). Higher reacts faster and passes more noise;
    must stay below 1/dt for the discrete update to be stable."""
    dt_s: float = 0.001
    """Update period (the physics / robot control rate)."""

    def __post_init__(self) -> None:
        if not np.isfinite(self.dt_s) or self.dt_s <= 0:
            raise ValueError(f"dt_s must be > 0, got {self.dt_s}")
        gains = np.atleast_1d(np.asarray(self.gain_per_s, dtype=float))
        if not np.all(np.isfinite(gains)) or np.any(gains <= 0):
            raise ValueError(f"gain_per_s must be > 0, got {self.gain_per_s}")
        if np.any(gains * self.dt_s >= 1.0):
            raise ValueError(
                f"gain_per_s * dt_s must be < 1 for a stable discrete observer, "
                f"got gain {self.gain_per_s} with dt {self.dt_s}"
            )


class MomentumObserver:
    """Discrete generalised-momentum observer; one ``update`` per control period.

    Args:
        model: rigid-body model the estimate is computed with (its errors show up in
            the estimate, as on a real robot).
        config: gain and period.
    """

    def __init__(self, model: RigidBodyModel, config: MomentumObserverConfig | None = None) -> None:
        self.model = model
        self.config = config or MomentumObserverConfig()
        self.terms = terms_function(model)
        """(q, dq) -> MomentumTerms for this model; a caller that needs g(q) too (an
        impedance law) computes the terms once and passes them to ``update``."""
        self._gain = np.asarray(self.config.gain_per_s, dtype=float)
        self._dt_s = self.config.dt_s
        self._p0: np.ndarray | None = None
        self._integral: np.ndarray | None = None
        self._r: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the history; the next ``update`` re-anchors p0 (estimate restarts at 0)."""
        self._p0 = None
        self._integral = None
        self._r = None

    @property
    def tau_env_nm(self) -> np.ndarray | None:
        """Latest residual r: torque the environment applies to the joints (None before
        the first update)."""
        return None if self._r is None else self._r.copy()

    @property
    def tau_ext_nm(self) -> np.ndarray | None:
        """Latest estimate in Franka's sign convention, ``-r``, as ``update`` returns it
        (None before the first update)."""
        return None if self._r is None else -self._r

    def update(
        self,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        tau_nm: np.ndarray,
        terms: MomentumTerms | None = None,
    ) -> np.ndarray:
        """Advance one period and return tau_ext in Franka's sign convention.

        Args:
            q_rad, dq_rad_s: measured state now.
            tau_nm: every modelled joint torque acting from now until the next update
                other than gravity and inertia: the commanded motor torque minus the
                friction model. Whatever is left out ends up in the estimate.
            terms: ``self.terms(q_rad, dq_rad_s)`` when the caller has computed them
                already (it must be at this q, dq); computed here otherwise.
        """
        self.integrate(q_rad, dq_rad_s, tau_nm, terms)
        assert self._r is not None  # set by integrate
        return -self._r

    def integrate(
        self,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        tau_nm: np.ndarray,
        terms: MomentumTerms | None = None,
    ) -> None:
        """``update`` without building its return value, for a caller that reads only
        the last of several updates (``tau_ext_nm``), as the simulated follower does."""
        p, coriolis_t_dq, g = self.terms(q_rad, dq_rad_s) if terms is None else terms
        if self._p0 is None:
            self._p0 = p.copy()
            self._integral = np.zeros_like(p)
        integral = self._integral
        assert integral is not None  # set with _p0
        # r_k from the integral over [0, t_k); then integrate the input held over the
        # next period (forward Euler), including the r_k just estimated.
        r = self._gain * (p - self._p0 - integral)
        self._r = r
        integral += self._dt_s * (tau_nm + coriolis_t_dq - g + r)
