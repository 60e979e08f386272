"""Participants' answers: NASA-TLX submissions (with optional pairwise weights) and feedback.

A submission is validated completely before anything is written; a refused one raises
:class:`TLXValidationError` (or :class:`DuplicateSubmissionError`) and leaves the
database unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from gelloforce.studies.errors import (
    DuplicateSubmissionError,
    StudyValidationError,
    TLXValidationError,
)
from gelloforce.studies.models import (
    Condition,
    Feedback,
    Participant,
    TLXPairwiseChoice,
    TLXResponse,
    utcnow,
)
from gelloforce.studies.sessions import condition_of
from gelloforce.studies.tlx import raw_tlx, validate_pairwise, validate_ratings

MAX_FEEDBACK_CHARS = 10_000


def submit_tlx(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    ratings: Mapping[str, object],
    pairwise: Mapping[tuple[str, str], str] | None = None,
    *,
    at: datetime | None = None,
    commit: bool = True,
) -> TLXResponse:
    """Store one TLX response of ``participant`` for ``condition``.

    Args:
        condition: the condition object, its key ("A") or its blind label.
        ratings: the six subscale ratings, 0-100 in steps of 5 (performance: 0 = perfect).
        pairwise: optionally the 15 pairwise choices for the weighted TLX, mapping a pair
            of subscale keys (any order) to the chosen key.
        commit: False leaves the transaction open, for callers that write more in the
            same unit of work (the token redemption does).

    Raises:
        TLXValidationError: bad or missing ratings or pairwise choices, a withdrawn
            participant, or a condition of another study.
        DuplicateSubmissionError: this participant already answered for this condition.
    """
    clean = validate_ratings(ratings)
    choices = validate_pairwise(pairwise) if pairwise is not None else None
    if participant.withdrawn:
        raise TLXValidationError(
            f"participant {participant.code} has withdrawn; no answers are taken"
        )
    try:
        cond = condition_of(participant, condition)
    except (StudyValidationError, LookupError) as exc:
        raise TLXValidationError(str(exc)) from None
    if _already_answered(session, participant, cond):
        raise DuplicateSubmissionError(_duplicate_message(participant, cond))
    response = TLXResponse(
        participant_id=participant.id,
        condition_id=cond.id,
        submitted_at=at or utcnow(),
        raw_score=raw_tlx(clean),
        **clean,
    )
    if choices is not None:
        response.pairwise = [
            TLXPairwiseChoice(first=a, second=b, chosen=winner)
            for (a, b), winner in choices.items()
        ]
    # Through the relationship, so an already loaded participant sees the answer at once.
    participant.tlx_responses.append(response)
    try:
        session.flush()
        if commit:
            session.commit()
    except IntegrityError as exc:
        # Another process answered between our check and our insert (unique constraint).
        session.rollback()
        raise DuplicateSubmissionError(_duplicate_message(participant, cond)) from exc
    except Exception:
        session.rollback()
        raise
    return response


def _already_answered(session: Session, participant: Participant, cond: Condition) -> bool:
    query = select(TLXResponse.id).where(
        TLXResponse.participant_id == participant.id, TLXResponse.condition_id == cond.id
    )
    return session.scalar(query) is not None


def _duplicate_message(participant: Participant, cond: Condition) -> str:
    return (
        f"participant {participant.code} already submitted a TLX for {cond.blind_label}; "
        "a second submission is refused (the first one stands)"
    )


def submit_feedback(
    session: Session, participant: Participant, text: str, *, at: datetime | None = None
) -> Feedback:
    """Store the participant's free-text feedback (an empty text records "declined")."""
    if not isinstance(text, str):
        raise StudyValidationError("feedback must be text")
    if len(text) > MAX_FEEDBACK_CHARS:
        raise StudyValidationError(f"feedback is longer than {MAX_FEEDBACK_CHARS} characters")
    if participant.feedback is not None:
        raise StudyValidationError(f"participant {participant.code} already gave feedback")
    participant.feedback = Feedback(text=text.strip(), submitted_at=at or utcnow())
    try:
        session.commit()
    except Exception:
        session.rollback()
        raise
    return participant.feedback
