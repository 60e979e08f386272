"""Validated input records of the service layer (plain dataclasses, apart from the ORM models).

The web app builds its pydantic forms around these; the CLI builds them from arguments.
Every rule lives in ``__post_init__`` and raises :class:`StudyValidationError`, so both
front ends refuse the same bad input with the same message.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from gelloforce.control.feedback.registry import law_names, law_spec
from gelloforce.studies.allocation import validate_block_size
from gelloforce.studies.errors import StepOrderError, StudyValidationError

#: When the TLX is asked: after each condition, or for both conditions at the end.
TLX_TIMINGS: tuple[str, ...] = ("per_condition", "end")

#: Ordinal scale for prior experience with robots and with teleoperation.
EXPERIENCE_LEVELS: tuple[str, ...] = ("none", "little", "moderate", "extensive")

CONDITION_KEYS: tuple[str, str] = ("A", "B")

_CODE_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")

DEFAULT_PRACTICE_DURATION_S = 120.0

_REVEALING_WORDS = {
    "force",
    "feedback",
    "haptic",
    "fp",
    "fp_jacobian",
    "jacobian",
    "original",
    "compensation",
    "compensated",
    "gravity",
    "weightless",
}


@dataclass(frozen=True)
class ConditionSpec:
    """One arm: the label participants see and the controller the rig runs."""

    key: str
    """"A" or "B"; the letters of the AB/BA sequences."""
    blind_label: str
    """What participants are told, e.g. "Controller A"; must not reveal the controller."""
    feedback_law: str
    """A registered feedback law (``control/feedback/registry.py``)."""
    k_f: float
    """Force-feedback gain of ``tau_l = -k_f * tau_ext`` (dimensionless, >= 0)."""
    compensation: bool = False
    """Leader compensation (gravity, friction, joint-limit barriers) on in this condition."""

    def __post_init__(self) -> None:
        if self.key not in CONDITION_KEYS:
            raise StudyValidationError(f"condition key must be A or B, got {self.key!r}")
        if not self.blind_label.strip():
            raise StudyValidationError(f"condition {self.key}: blind label is empty")
        if self.feedback_law not in law_names():
            raise StudyValidationError(
                f"condition {self.key}: feedback law {self.feedback_law!r} is not one of "
                f"{', '.join(law_names())}"
            )
        if isinstance(self.k_f, bool) or not isinstance(self.k_f, int | float):
            raise StudyValidationError(f"condition {self.key}: k_f must be a number")
        if not math.isfinite(self.k_f) or self.k_f < 0:
            raise StudyValidationError(
                f"condition {self.key}: k_f must be finite and >= 0, got {self.k_f}"
            )
        if not isinstance(self.compensation, bool):
            raise StudyValidationError(f"condition {self.key}: compensation must be true or false")
        # A label that names the controller would unblind the participant.
        words = set(re.findall(r"[a-z_]+", self.blind_label.lower()))
        if words & _REVEALING_WORDS:
            raise StudyValidationError(
                f"condition {self.key}: blind label {self.blind_label!r} reveals the controller; "
                'use a neutral label such as "Controller A"'
            )

    def effective_setup(self) -> tuple[str, float, bool]:
        """What the rig does in this condition: (law, k_f, compensation), with every
        condition that feeds no force back (a law without a gain, or any law with
        k_f = 0: ``fp`` at k_f 0 is ``none``) as ``("none", 0.0, compensation)``."""
        if self.k_f == 0 or not law_spec(self.feedback_law).has_gain:
            return ("none", 0.0, self.compensation)
        return (self.feedback_law, float(self.k_f), self.compensation)


@dataclass(frozen=True)
class StudySpec:
    """Everything needed to create a study."""

    name: str
    task: str
    conditions: tuple[ConditionSpec, ConditionSpec]
    protocol: str = ""
    practice_duration_s: float = DEFAULT_PRACTICE_DURATION_S
    """Free practice before each trial; the paper gives two minutes."""
    tlx_timing: str = "per_condition"
    block_size: int = 4
    """Permuted-block size of the allocation table (even)."""
    allocation_seed: int | None = None
    """Seed of the allocation table; None draws one (and stores it)."""

    def __post_init__(self) -> None:
        if not self.name.strip():
            raise StudyValidationError("study name is empty")
        if not self.task.strip():
            raise StudyValidationError("study task is empty")
        keys = sorted(c.key for c in self.conditions)
        if keys != list(CONDITION_KEYS):
            raise StudyValidationError(f"a study needs conditions A and B, got {keys}")
        labels = {c.blind_label for c in self.conditions}
        if len(labels) != 2:
            raise StudyValidationError("the two conditions need different blind labels")
        setups = {c.effective_setup() for c in self.conditions}
        if len(setups) != 2:
            a, b = self.conditions
            comp = f"compensation {'on' if a.compensation else 'off'}"
            if a.effective_setup()[0] == "none":
                what = (
                    f"no force feedback: {a.feedback_law} with k_f {a.k_f:g} and "
                    f"{b.feedback_law} with k_f {b.k_f:g} both feed no force back, {comp}"
                )
            else:
                what = f"{a.feedback_law}, k_f {a.k_f:g}, {comp}"
            raise StudyValidationError(
                f"the two conditions run the same controller ({what})"
                ": a comparison of a controller with itself cannot answer anything"
            )
        if not (math.isfinite(self.practice_duration_s) and self.practice_duration_s >= 0):
            raise StudyValidationError(
                f"practice duration must be >= 0 s, got {self.practice_duration_s}"
            )
        if self.tlx_timing not in TLX_TIMINGS:
            raise StudyValidationError(
                f"tlx timing must be one of {', '.join(TLX_TIMINGS)}, got {self.tlx_timing!r}"
            )
        try:
            validate_block_size(self.block_size)
        except ValueError as exc:
            raise StudyValidationError(str(exc)) from None
        if self.allocation_seed is not None and not (
            isinstance(self.allocation_seed, int) and 0 <= self.allocation_seed < 2**63
        ):
            raise StudyValidationError(
                f"allocation seed must be an integer in [0, 2^63), got {self.allocation_seed!r}"
            )


@dataclass(frozen=True)
class DemographicsSpec:
    """Demographics asked at enrolment; every field optional (participants may decline)."""

    age_years: int | None = None
    gender: str | None = None
    robot_experience: str | None = None
    """One of :data:`EXPERIENCE_LEVELS`."""
    teleoperation_experience: str | None = None
    """One of :data:`EXPERIENCE_LEVELS`."""

    def __post_init__(self) -> None:
        if self.age_years is not None and (
            isinstance(self.age_years, bool)
            or not isinstance(self.age_years, int)
            or not 16 <= self.age_years <= 120
        ):
            raise StudyValidationError(
                f"age must be a whole number of years 16-120, got {self.age_years!r}"
            )
        if self.gender is not None and len(self.gender) > 50:
            raise StudyValidationError("gender: at most 50 characters")
        for name in ("robot_experience", "teleoperation_experience"):
            value = getattr(self, name)
            if value is not None and value not in EXPERIENCE_LEVELS:
                raise StudyValidationError(
                    f"{name.replace('_', ' ')} must be one of {', '.join(EXPERIENCE_LEVELS)}, got {value!r}"
                )


def validate_participant_code(code: str) -> str:
    """A pseudonymous code: 1-32 letters, digits, '-' or '_' (never a name or an e-mail)."""
    if not isinstance(code, str) or not _CODE_RE.match(code):
        raise StudyValidationError(
            f"participant code {code!r} must be 1-32 letters, digits, '-' or '_' "
            "(a pseudonym, not a name or e-mail address)"
        )
    return code


@dataclass(frozen=True)
class Step:
    """The next thing to do in a participant's guided session."""

    kind: str
    """"consent", "practice", "trial", "outcome", "tlx", "feedback", "done" or "withdrawn"."""
    period: int | None = None
    condition_key: str | None = None
    condition_label: str | None = None
    """Blind label: safe to show to the participant."""
    in_progress: bool = False
    """The step was started and not finished (the session is resuming after an interruption)."""
    remaining_s: float | None = None
    """For practice: seconds of the practice duration left (0 once it has run out)."""
    interrupted: str | None = None
    """Why a step in progress cannot simply go on (it must be restarted), else None."""
    extra: dict[str, object] = field(default_factory=dict)

    def condition_period(self) -> tuple[str, int]:
        """The (condition key, period) of a practice, trial or TLX step; StepOrderError for
        a step that has none (consent, outcome of nothing, done)."""
        if self.condition_key is None or self.period is None:
            raise StepOrderError(f"{self.describe()} has no condition and period")
        return self.condition_key, self.period

    def describe(self) -> str:
        """A one-line human description, e.g. "practice, period 1, Controller B (in progress)"."""
        parts = [self.kind]
        if self.period is not None:
            parts.append(f"period {self.period}")
        if self.condition_label:
            parts.append(self.condition_label)
        text = ", ".join(parts)
        if self.interrupted:
            return f"{text} (interrupted)"
        return f"{text} (in progress)" if self.in_progress else text
