"""Force-feedback laws, looked up by name: ``make_feedback_law("fp", k_f=0.05)``.

Each law maps the follower's (conditioned) external torque to a raw leader joint torque.
Shared conditioning (bias, deadband, low-pass, damping, saturation, rate limit) and the
passivity guard live in :mod:`gelloforce.control.feedback.conditioning` and
:mod:`gelloforce.control.feedback.passivity`, so every law gets identical safety treatment.
"""

from gelloforce.control.feedback.laws import (
    FEEDBACK_LAWS,
    FeedbackLaw,
    ForcePositionFeedback,
    JacobianForcePositionFeedback,
    NoFeedback,
    make_feedback_law,
)

__all__ = [
    "FEEDBACK_LAWS",
    "FeedbackLaw",
    "ForcePositionFeedback",
    "JacobianForcePositionFeedback",
    "NoFeedback",
    "make_feedback_law",
]
