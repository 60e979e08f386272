"""The followers' last safety net on a target: no joint faster than the robot can go.

Behind the loop's engage ramp, every follower (the simulated Panda, the Panda over
panda-python, the FR3 over pylibfranka) moves its target at most ``max_speed * dt`` from
the previous one per ``command``, ``dt`` being the time since the previous command. The
rule was once a fixed step per call (0.05 rad): 2.5 rad/s at the 50 Hz of the
demonstrations, but 25 rad/s at 500 Hz and 50 rad/s at 1 kHz, so no net at all where the
loop runs fast. Now it is a speed, the robot's own joint velocity limits by default.

``dt`` is clamped to [:data:`MIN_COMMAND_INTERVAL_S`, :data:`MAX_COMMAND_INTERVAL_S`]:
two commands in the same instant still move (a millisecond's worth), and the first
command after a pause, or after :meth:`CommandInterval.reset`, moves at most one 50 Hz
tick's worth; a loop slower than 50 Hz is held below the speed accordingly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from gelloforce.control.follower.panda_constants import DOF

#: The shortest interval a command is credited with (1 kHz, libfranka's own rate).
MIN_COMMAND_INTERVAL_S = 0.001
#: The longest (one tick at the 50 Hz of the demonstrations): a command after a pause
#: does not jump by the whole pause's worth of speed.
MAX_COMMAND_INTERVAL_S = 0.02


def validate_speed_limits(name: str, value: Sequence[float]) -> np.ndarray:
    """``value`` as a (7,) array of finite speeds > 0 (rad/s), or ValueError naming it."""
    speeds = np.asarray(value, dtype=float)
    if speeds.shape != (DOF,) or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise ValueError(f"{name} must be {DOF} finite speeds > 0 (rad/s), got {value}")
    return speeds


class CommandInterval:
    """The time since the previous command by ``clock`` (the simulation's time or the
    monotonic clock), clamped as the module says."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._last: float | None = None

    def reset(self) -> None:
        """The next command counts as the first (after a hold, a reset)."""
        self._last = None

    def next(self) -> float:
        now = self._clock()
        last, self._last = self._last, now
        if last is None:
            return MAX_COMMAND_INTERVAL_S
        return min(max(now - last, MIN_COMMAND_INTERVAL_S), MAX_COMMAND_INTERVAL_S)


def limit_speed(
    previous: np.ndarray, target: np.ndarray, max_speed_rad_s: np.ndarray, dt_s: float
) -> np.ndarray:
    """``target``, moved back towards ``previous`` where it is further than
    ``max_speed_rad_s * dt_s`` (per joint)."""
    step = max_speed_rad_s * dt_s
    return previous + np.minimum(np.maximum(target - previous, -step), step)
