"""Force-feedback laws, looked up by name in :mod:`gelloforce.control.feedback.registry`.

Each law maps the follower's (conditioned) external torque to a raw leader joint torque.
Shared conditioning (bias, deadband, low-pass, damping, saturation, rate limit) and the
passivity guard live in :mod:`gelloforce.control.feedback.conditioning` and
:mod:`gelloforce.control.feedback.passivity`, so every law gets identical safety treatment.
"""

from gelloforce.control.feedback.gain_limits import DEFAULT_K_F, K_F_LIMITS, KfLimits
from gelloforce.control.feedback.laws import (
    FeedbackLaw,
    ForcePositionFeedback,
    JacobianForcePositionFeedback,
    NoFeedback,
)
from gelloforce.control.feedback.registry import (
    LAWS,
    LawInputs,
    LawSpec,
    law_names,
    law_spec,
    register_law,
)

__all__ = [
    "DEFAULT_K_F",
    "K_F_LIMITS",
    "LAWS",
    "FeedbackLaw",
    "ForcePositionFeedback",
    "JacobianForcePositionFeedback",
    "KfLimits",
    "LawInputs",
    "LawSpec",
    "NoFeedback",
    "law_names",
    "law_spec",
    "register_law",
]
