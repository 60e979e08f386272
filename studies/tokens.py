"""One-time links for the participant's TLX form on their own device.

The token is a 256-bit random string handed out once; only its SHA-256 is stored, so a
copy of the database does not hold working links. A token opens exactly one form (one
participant, one condition) and is consumed in the same transaction that stores the
answers, so a refused submission leaves it usable for a corrected one.
"""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Mapping
from datetime import datetime, timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from gelloforce.studies._tx import commit
from gelloforce.studies.answers import _already_answered, _duplicate_message, submit_tlx
from gelloforce.studies.errors import DuplicateSubmissionError, StudyValidationError, TokenError
from gelloforce.studies.models import Condition, Participant, TLXResponse, TLXToken, utcnow
from gelloforce.studies.sessions import condition_of

DEFAULT_TOKEN_TTL_S = 24 * 3600.0


def hash_token(token: str) -> str:
    """The stored form of a token (hex SHA-256)."""
    return hashlib.sha256(token.encode()).hexdigest()


def issue_tlx_token(
    session: Session,
    participant: Participant,
    condition: Condition | str,
    *,
    ttl_s: float = DEFAULT_TOKEN_TTL_S,
    now: datetime | None = None,
) -> str:
    """Create a one-time token for ``participant``'s TLX form of ``condition``; returns it once."""
    if participant.withdrawn:
        raise StudyValidationError(f"participant {participant.code} has withdrawn")
    if ttl_s <= 0:
        raise StudyValidationError(f"token lifetime must be > 0 s, got {ttl_s}")
    cond = condition_of(participant, condition)
    if _already_answered(session, participant, cond):
        raise DuplicateSubmissionError(_duplicate_message(participant, cond))
    token = secrets.token_urlsafe(32)
    issued = now or utcnow()
    # "New link" replaces the form's earlier links: only the newest one opens it.
    for old in session.scalars(
        select(TLXToken).where(
            TLXToken.participant_id == participant.id,
            TLXToken.condition_id == cond.id,
            TLXToken.used_at.is_(None),
            TLXToken.superseded_at.is_(None),
        )
    ):
        old.superseded_at = issued
    session.add(
        TLXToken(
            token_hash=hash_token(token),
            participant_id=participant.id,
            condition_id=cond.id,
            created_at=issued,
            expires_at=issued + timedelta(seconds=ttl_s),
        )
    )
    commit(session, "could not issue token")
    return token


def _lookup(session: Session, token: str, now: datetime | None) -> TLXToken:
    row = session.get(TLXToken, hash_token(token)) if isinstance(token, str) and token else None
    if row is None:
        raise TokenError("unknown link: ask the experimenter for a new one")
    if row.used_at is not None:
        raise TokenError("this link was already used; the answers were recorded")
    if row.superseded_at is not None:
        raise TokenError(
            "this link was replaced by a newer one: use the latest link or QR code the "
            "experimenter shows"
        )
    if (now or utcnow()) >= row.expires_at:
        raise TokenError("this link has expired: ask the experimenter for a new one")
    participant = session.get(Participant, row.participant_id)
    if participant is None or participant.withdrawn:
        raise TokenError("this link is no longer valid")
    return row


def _who(session: Session, row: TLXToken) -> tuple[Participant, Condition]:
    """The participant and condition a looked-up token belongs to."""
    participant = session.get(Participant, row.participant_id)
    condition = session.get(Condition, row.condition_id)
    if participant is None or condition is None:  # the foreign keys forbid it
        raise TokenError("this link is no longer valid")
    return participant, condition


def resolve_tlx_token(
    session: Session, token: str, *, now: datetime | None = None
) -> tuple[Participant, Condition]:
    """Who and which condition a token opens, without consuming it (to render the form).
    A form whose answers are already stored (through another link) is refused here, so
    nobody fills in a form that cannot be submitted."""
    participant, condition = _who(session, _lookup(session, token, now))
    if _already_answered(session, participant, condition):
        raise TokenError(_duplicate_message(participant, condition))
    return participant, condition


def redeem_tlx_token(
    session: Session, token: str, *, now: datetime | None = None
) -> tuple[Participant, Condition]:
    """Consume a token and return (participant, condition); refuses unknown, used, expired ones."""
    row = _lookup(session, token, now)
    who = _who(session, row)
    row.used_at = now or utcnow()
    commit(session, "could not redeem token")
    return who


def submit_tlx_with_token(
    session: Session,
    token: str,
    ratings: Mapping[str, object],
    pairwise: Mapping[tuple[str, str], str] | None = None,
    *,
    now: datetime | None = None,
) -> TLXResponse:
    """Store the answers of the form a token opened and consume the token, atomically."""
    row = _lookup(session, token, now)
    participant, condition = _who(session, row)
    response = submit_tlx(session, participant, condition, ratings, pairwise, at=now, commit=False)
    row.used_at = now or utcnow()
    commit(session, "could not store answers")
    return response
