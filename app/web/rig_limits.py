"""The rig's k_f limits, and the check every study condition passes at creation.

A condition the rig would refuse must never reach a participant: the control loop's
``set_kf`` refuses ``k_f`` outside ``[0, k_f_max]`` (and above the stable maximum without
the passivity guard), so a study is checked against the same numbers when it is created.
The numbers come from the running control process's status when there is one, else from
the loop's own defaults (``control.loop``), which is what ``gelloforce control`` starts with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gelloforce.studies.errors import StudyValidationError


@dataclass(frozen=True)
class RigLimits:
    """What ``set_kf`` of the rig accepts."""

    k_f_max: float
    """Largest ``k_f`` the loop accepts at all."""
    k_f_safe_max: float
    """Largest ``k_f`` that stays stable without the passivity guard (the form's default)."""
    passivity_guard: bool
    source: str
    """Where the numbers came from, for messages ("the running rig", "the rig's defaults")."""

    def check(self, key: str, feedback_law: str, k_f: float) -> None:
        """Raise :class:`StudyValidationError` naming the limit when the rig would refuse."""
        if feedback_law == "none" and k_f != 0:
            raise StudyValidationError(
                f"condition {key}: controller 'none' applies no feedback, so k_f must be 0 "
                f"(got {k_f:g})"
            )
        if not 0 <= k_f <= self.k_f_max:
            raise StudyValidationError(
                f"condition {key}: k_f {k_f:g} is outside the range the rig allows, "
                f"[0, {self.k_f_max:g}] ({self.source}); the stable maximum is "
                f"{self.k_f_safe_max:g}"
            )
        if k_f > self.k_f_safe_max and not self.passivity_guard:
            raise StudyValidationError(
                f"condition {key}: k_f {k_f:g} exceeds the stable maximum "
                f"{self.k_f_safe_max:g} and the rig's passivity guard is off ({self.source})"
            )

    def check_conditions(self, conditions: Any) -> None:
        """Check every ``ConditionSpec`` of a study spec."""
        for cond in conditions:
            self.check(cond.key, cond.feedback_law, float(cond.k_f))


def default_limits() -> RigLimits:
    """The control loop's defaults (``LoopConfig`` and ``K_F_SAFE_MAX``)."""
    from gelloforce.control.loop import K_F_SAFE_MAX, LoopConfig

    config = LoopConfig()
    return RigLimits(
        k_f_max=config.k_f_max,
        k_f_safe_max=K_F_SAFE_MAX,
        passivity_guard=config.passivity_guard,
        source="the rig's defaults",
    )


def rig_limits(state: Any) -> RigLimits:
    """The running rig's limits from its last status, else the defaults."""
    status = state.rig.health().get("status") or {}
    try:
        return RigLimits(
            k_f_max=float(status["k_f_max"]),
            k_f_safe_max=float(status["k_f_safe_max"]),
            passivity_guard=bool(status["passivity_guard"]),
            source="the running rig",
        )
    except (KeyError, TypeError, ValueError):
        return default_limits()
