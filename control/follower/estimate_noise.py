"""Seeded sensor noise and slowly drifting bias for a simulated tau_ext estimate.

A real Franka's ``tau_ext_hat_filtered`` is never zero in free motion: torque-sensor
noise, offsets that drift with temperature, and model error (see ModelError in
control/dynamics.py). This module adds the first two; seeded so runs repeat exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gelloforce.control.follower.panda_constants import DOF


def _per_joint(name: str, value: float | tuple[float, ...]) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (DOF,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and >= 0 (one value or {DOF}), got {value}")
    return arr


@dataclass(frozen=True)
class EstimateNoise:
    """Noise added to the simulated estimate (defaults: a plausible Panda, ~0.1-0.5 Nm)."""

    white_std_nm: float | tuple[float, ...] = (0.08, 0.08, 0.08, 0.08, 0.03, 0.03, 0.03)
    """Per-sample Gaussian noise (std) at the physics rate."""
    bias_std_nm: float | tuple[float, ...] = (0.3, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1)
    """Stationary std of the drifting offset (an Ornstein-Uhlenbeck process)."""
    bias_time_constant_s: float = 30.0
    """How slowly the offset wanders."""
    seed: int = 0

    def __post_init__(self) -> None:
        _per_joint("white_std_nm", self.white_std_nm)
        _per_joint("bias_std_nm", self.bias_std_nm)
        if not np.isfinite(self.bias_time_constant_s) or self.bias_time_constant_s <= 0:
            raise ValueError(f"bias_time_constant_s must be > 0, got {self.bias_time_constant_s}")

    @classmethod
    def none(cls) -> EstimateNoise:
        """No noise at all (for testing the estimator itself)."""
        return cls(white_std_nm=0.0, bias_std_nm=0.0)


class EstimateNoiseSource:
    """Draws the noise sample for each physics step (or the last of several)."""

    def __init__(self, config: EstimateNoise, dt_s: float) -> None:
        self.config = config
        self._white = _per_joint("white_std_nm", config.white_std_nm)
        self._bias_std = _per_joint("bias_std_nm", config.bias_std_nm)
        self._decay = float(np.exp(-dt_s / config.bias_time_constant_s))
        # Innovation std that keeps the OU process at its stationary std.
        self._innovation = self._bias_std * np.sqrt(1.0 - self._decay**2)
        self._rng = np.random.default_rng(config.seed)
        self.bias_nm = self._bias_std * self._rng.standard_normal(DOF)

    def reseed(self, episode_seed: int) -> None:
        """Start the noise afresh for a scene seed: the bias and every later draw then
        depend only on (config seed, ``episode_seed``), not on what ran before. A
        rollout or a demonstration on seed s is then the same whichever rig ran it and
        after what (rollouts side by side, recordings in several workers)."""
        self._rng = np.random.default_rng([int(self.config.seed), int(episode_seed)])
        self.bias_nm = self._bias_std * self._rng.standard_normal(DOF)

    def sample(self, n_steps: int = 1) -> np.ndarray:
        """Bias + white noise (7,) of the ``n_steps``-th step from now; advances the bias.

        Draws for all ``n_steps`` steps in one generator call (the simulated follower
        reads the estimate only after a control tick's steps, so it asks for the tick's
        last sample): ``standard_normal`` fills its output in order, so the draws, the
        bias and the sample are exactly what ``n_steps`` calls of ``sample()`` give.
        """
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        draws = self._rng.standard_normal((n_steps, 2, DOF))
        if n_steps == 1:  # the same update as one array operation: cheaper for one step
            self.bias_nm = self._decay * self.bias_nm + self._innovation * draws[0, 0]
        else:
            innovations = (self._innovation * draws[:, 0]).T.tolist()  # per joint, in order
            self.bias_nm = np.array(
                [
                    _ou_recursion(bias, self._decay, column)
                    for bias, column in zip(self.bias_nm.tolist(), innovations, strict=True)
                ]
            )
        return self.bias_nm + self._white * draws[-1, 1]


def _ou_recursion(value: float, decay: float, innovations: list[float]) -> float:
    """``value = decay * value + innovation`` for each innovation in turn; the last value.

    On Python floats: the same IEEE double multiply and add numpy does element-wise, so
    the result is bit-identical to the per-step array update, at a third of its cost
    for a 20-step tick (no ufunc dispatch per step).
    """
    for innovation in innovations:
        value = decay * value + innovation
    return value
