"""The rig's k_f limits, and the check every study condition passes at creation.

A condition the rig would refuse must never reach a participant: the control loop's
``set_kf`` refuses ``k_f`` outside ``[0, k_f_max]`` (and above the stable maximum without
the passivity guard), so a study is checked against the same numbers when it is created.
The numbers come from the running control process's status when there is one, else from
the loop's own defaults (``control.loop``), which is what ``gelloforce control`` starts with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from gelloforce.control.feedback.gain_limits import KfLimits
from gelloforce.control.feedback.registry import law_spec
from gelloforce.studies.errors import StudyValidationError

if TYPE_CHECKING:
    from collections.abc import Iterable

    from gelloforce.app.web.state import AppState
    from gelloforce.studies.schemas import ConditionSpec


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
        """Raise :class:`StudyValidationError` naming the condition and the limit when the
        rig would refuse (the loop's own words, control/feedback/gain_limits.py)."""
        try:
            spec = law_spec(feedback_law)
        except ValueError as exc:
            raise StudyValidationError(f"condition {key}: {exc}") from None
        if not spec.has_gain and k_f != 0:
            raise StudyValidationError(
                f"condition {key}: controller {feedback_law!r} applies no feedback, so k_f "
                f"must be 0 (got {k_f:g})"
            )
        limits = KfLimits(stable_max=self.k_f_safe_max, hard_max=self.k_f_max)
        reason = limits.problem(k_f, self.passivity_guard)
        if reason is not None:
            raise StudyValidationError(f"condition {key}: {reason} ({self.source})")

    def check_conditions(self, conditions: Iterable[ConditionSpec]) -> None:
        """Check every ``ConditionSpec`` of a study spec."""
        for cond in conditions:
            self.check(cond.key, cond.feedback_law, float(cond.k_f))


def default_limits() -> RigLimits:
    """The control loop's defaults (``LoopConfig`` and ``K_F_LIMITS``)."""
    from gelloforce.control.loop import LoopConfig

    config = LoopConfig()
    return RigLimits(
        k_f_max=config.k_f_max,
        k_f_safe_max=config.k_f_limits.stable_max,
        passivity_guard=config.passivity_guard,
        source="the rig's defaults",
    )


def _float(value: object) -> float:
    """``float(value)`` of a JSON value; TypeError for one that is no number or string."""
    if isinstance(value, int | float | str):
        return float(value)
    raise TypeError(f"not a number: {value!r}")


def rig_limits(state: AppState) -> RigLimits:
    """The running rig's limits from its last status, else the defaults."""
    status = state.rig.health().get("status") or {}
    try:
        return RigLimits(
            k_f_max=_float(status["k_f_max"]),
            k_f_safe_max=_float(status["k_f_safe_max"]),
            passivity_guard=bool(status["passivity_guard"]),
            source="the running rig",
        )
    except (KeyError, TypeError, ValueError):
        return default_limits()
