"""k_f's limits, once: the default gain, the stable maximum and the hard maximum.

``set_kf`` on the loop, ``LoopConfig``'s check, the study conditions' check
(``app/web/rig_limits.py``), the API schemas' documented bounds and the consoles' slider
all read :data:`K_F_LIMITS`, so a limit changed here is changed everywhere, and every
refusal says the same thing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The gain the loop, the CLI and the forms start with (the paper's order of magnitude,
#: within the simulated rig's stable range).
DEFAULT_K_F = 0.015


@dataclass(frozen=True)
class KfLimits:
    """What the loop accepts as ``k_f``."""

    stable_max: float = 0.02
    """Largest k_f for which the simulated rig stays in steady contact at 50 Hz without
    the passivity guard (a k_f sweep against a fixed block with the default operator
    hand, docs/control.md and tests/control/test_loop_stability.py). It follows the
    virtual-wall bound b > K T / 2: with K = k_f * 600 Nm/rad (the follower's joint
    stiffness seen through the contact), T ≈ 2.5 ticks of lag and b ≈ 0.2 Nm s/rad of
    hand damping, k_f must stay near 0.02."""
    hard_max: float = 0.1
    """Largest k_f accepted at all; above ``stable_max`` only with the passivity guard."""

    def __post_init__(self) -> None:
        if not 0 < self.stable_max <= self.hard_max:
            raise ValueError(
                f"need 0 < stable_max <= hard_max, got {self.stable_max}, {self.hard_max}"
            )

    def problem(self, k_f: float, passivity_guard: bool) -> str | None:
        """Why ``k_f`` would be refused (None: it is accepted)."""
        if isinstance(k_f, bool) or not isinstance(k_f, int | float) or not math.isfinite(k_f):
            return f"k_f must be a finite number, got {k_f!r}"
        if not 0.0 <= k_f <= self.hard_max:
            return (
                f"k_f {k_f:g} is outside the range the rig allows, [0, {self.hard_max:g}]; "
                f"the stable maximum is {self.stable_max:g}"
            )
        if k_f > self.stable_max and not passivity_guard:
            return (
                f"k_f {k_f:g} exceeds the stable maximum {self.stable_max:g} and the "
                "passivity guard is off"
            )
        return None

    def check(self, k_f: float, passivity_guard: bool) -> None:
        """Raise ValueError with :meth:`problem`'s reason when ``k_f`` is refused."""
        reason = self.problem(k_f, passivity_guard)
        if reason is not None:
            raise ValueError(reason)


#: The limits of the loop as ``gelloforce control`` starts it.
K_F_LIMITS = KfLimits()
