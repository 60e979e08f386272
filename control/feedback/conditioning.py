"""Signal conditioning shared by every feedback law.

A Franka's ``tau_ext_hat_filtered`` is never zero in free motion (model error, friction,
payload), so feeding it back raw makes the leader drift and buzz. At start-up we measure
it while nothing touches the robot and keep its mean as a bias and ``deadband_sigma``
standard deviations as a deadband: below it the operator feels nothing, as the paper
requires. A first-order low-pass removes the rest of the noise; on the output side,
leader damping, per-joint saturation below the servo's current limit and a slew-rate
limit keep what reaches the operator smooth and bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ConditioningConfig:
    """Parameters of :class:`TorqueConditioner`."""

    #: Deadband half-width in standard deviations of the free-motion reading.
    deadband_sigma: float = 3.0
    #: Smallest deadband (Nm), so a perfectly quiet start-up still gets one.
    min_deadband_nm: float = 0.05
    #: Cut-off of the first-order low-pass on tau_ext; 0 disables it.
    lowpass_hz: float = 15.0
    #: Viscous damping added on the leader (Nm s/rad), -b * dq_leader.
    leader_damping_nms: float = 0.0
    #: Leader torque slew-rate limit (Nm/s); 0 disables it.
    rate_limit_nm_s: float = 40.0

    def __post_init__(self) -> None:
        if self.deadband_sigma < 0 or self.min_deadband_nm < 0:
            raise ValueError("deadband parameters must be >= 0")
        if self.lowpass_hz < 0 or self.leader_damping_nms < 0 or self.rate_limit_nm_s < 0:
            raise ValueError("lowpass_hz, leader_damping_nms and rate_limit_nm_s must be >= 0")


@dataclass
class TorqueConditioner:
    """Input conditioning (bias, deadband, low-pass) and output shaping for the leader."""

    config: ConditioningConfig
    #: Largest leader torque per joint (Nm), from the servos' current limits.
    saturation_nm: np.ndarray
    dof: int = 7
    bias_nm: np.ndarray = field(init=False)
    deadband_nm: np.ndarray = field(init=False)
    _filtered: np.ndarray | None = field(init=False, default=None)
    _last_out: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.saturation_nm = np.broadcast_to(
            np.asarray(self.saturation_nm, float), (self.dof,)
        ).copy()
        if np.any(self.saturation_nm < 0):
            raise ValueError("saturation_nm must be >= 0")
        self.bias_nm = np.zeros(self.dof)
        self.deadband_nm = np.full(self.dof, self.config.min_deadband_nm)
        self._last_out = np.zeros(self.dof)

    def calibrate(self, free_motion_samples_nm: np.ndarray) -> None:
        """Bias and deadband from ``(N, dof)`` readings taken with nothing in contact."""
        samples = np.asarray(free_motion_samples_nm, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != self.dof or samples.shape[0] < 2:
            raise ValueError(f"need at least 2 samples of shape (N, {self.dof})")
        self.bias_nm = samples.mean(axis=0)
        self.deadband_nm = np.maximum(
            self.config.deadband_sigma * samples.std(axis=0), self.config.min_deadband_nm
        )
        self.reset()

    def reset(self) -> None:
        self._filtered = None
        self._last_out = np.zeros(self.dof)

    def condition_input(self, tau_ext_nm: np.ndarray, dt_s: float) -> np.ndarray:
        """Bias removal, soft deadband (continuous at its edge), first-order low-pass."""
        x = np.asarray(tau_ext_nm, dtype=float) - self.bias_nm
        x = np.sign(x) * np.maximum(np.abs(x) - self.deadband_nm, 0.0)
        if self.config.lowpass_hz <= 0:
            return x
        if self._filtered is None:
            self._filtered = x.copy()
        else:
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.config.lowpass_hz * dt_s)
            self._filtered += alpha * (x - self._filtered)
        return self._filtered.copy()

    def shape_output(
        self, tau_leader_nm: np.ndarray, dq_leader_rad_s: np.ndarray, dt_s: float
    ) -> np.ndarray:
        """Damping, saturation, then slew-rate limit; returns the torque to command."""
        tau = np.asarray(tau_leader_nm, dtype=float) - self.config.leader_damping_nms * np.asarray(
            dq_leader_rad_s, dtype=float
        )
        tau = np.minimum(np.maximum(tau, -self.saturation_nm), self.saturation_nm)
        if self.config.rate_limit_nm_s > 0:
            step = self.config.rate_limit_nm_s * dt_s
            tau = np.minimum(np.maximum(tau, self._last_out - step), self._last_out + step)
        self._last_out = tau
        return tau
