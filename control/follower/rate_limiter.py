"""Rate limiting of the FR3 follower's set-point and torque command, every 1 ms cycle.

The robot checks every command it receives against the FCI limits and stops with a
reflex when one is broken. Rather than hoping that the targets arriving at 50 Hz are
smooth enough, the 1 kHz loop moves its joint set-point towards the latest target
with bounded velocity (the position-based envelope), acceleration and jerk, and limits
the change of the commanded torque per cycle, the same idea as libfranka's
``limitRate`` (written here from the published limits, not from its source). Limits
and shares come from :mod:`gelloforce.control.follower.fr3_limits`.
"""

from __future__ import annotations

import numpy as np

from gelloforce.control.follower import fr3_limits as lim

#: Below this distance the set-point approaches the target exponentially (time constant
#: ``APPROACH_TIME_S``) instead of on a braking parabola, whose infinite slope at zero
#: distance would make it chatter about the target.
APPROACH_TIME_S = 0.05
#: Velocity error is closed over this time, not in one cycle: what keeps the
#: acceleration request smooth enough for the jerk limit.
VELOCITY_TIME_S = 0.01


class SetpointLimiter:
    """A joint set-point that follows a target within the velocity, acceleration and jerk
    shares of the FR3's limits (``fr3_limits.SHARE``)."""

    def __init__(self, q_start_rad: np.ndarray) -> None:
        self.q = lim.clip_to_joint_limits(np.asarray(q_start_rad, dtype=float))
        self.v = np.zeros(lim.DOF)
        self.a = np.zeros(lim.DOF)
        self._a_max = lim.DDQ_MAX_RAD_S2 * lim.SHARE["acceleration"]
        self._j_max = lim.DDDQ_MAX_RAD_S3 * lim.SHARE["jerk"]
        # Brake on half the allowed acceleration: room for the jerk-limited ramp-down.
        self._a_brake = 0.5 * self._a_max

    def step(self, target_rad: np.ndarray, dt_s: float) -> np.ndarray:
        """Advance the set-point by ``dt_s`` towards ``target_rad``; returns it."""
        dt = max(float(dt_s), 1e-4)
        target = lim.clip_to_joint_limits(target_rad)
        err = target - self.q
        dist = np.abs(err)
        speed = np.minimum(np.sqrt(2.0 * self._a_brake * dist), dist / APPROACH_TIME_S)
        v_low, v_high = lim.velocity_bounds(self.q, lim.SHARE["velocity"])
        v_want = np.clip(np.sign(err) * speed, v_low, v_high)
        a_want = np.clip((v_want - self.v) / max(VELOCITY_TIME_S, dt), -self._a_max, self._a_max)
        self.a = self.a + np.clip(a_want - self.a, -self._j_max * dt, self._j_max * dt)
        v_next = np.clip(self.v + self.a * dt, v_low, v_high)
        self.a = (v_next - self.v) / dt
        self.v = v_next
        self.q = lim.clip_to_joint_limits(self.q + self.v * dt)
        return self.q.copy()


class TorqueRateLimiter:
    """Commanded torque within the torque share, changing by at most the torque-rate share
    of ``DTAU_MAX`` per 1 ms command (whatever the time between commands: the robot
    differences consecutive commands, so this is the conservative reading)."""

    def __init__(self, tau_start_nm: np.ndarray | None = None) -> None:
        self.tau = np.zeros(lim.DOF) if tau_start_nm is None else np.asarray(tau_start_nm, float)
        self._step = lim.DTAU_MAX_NM_S * lim.SHARE["torque_rate"] * lim.CONTROL_PERIOD_S
        self._max = lim.TAU_MAX_NM * lim.SHARE["torque"]

    def step(self, tau_nm: np.ndarray) -> np.ndarray:
        # Rate first, range second: clipping towards a range that holds the previous
        # command never lengthens the step.
        tau = self.tau + np.clip(np.asarray(tau_nm, float) - self.tau, -self._step, self._step)
        self.tau = np.clip(tau, -self._max, self._max)
        return self.tau.copy()
