"""One-time TLX tokens: only a hash is stored; unknown, used and expired tokens are refused."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import select

from gelloforce.studies.errors import DuplicateSubmissionError, TLXValidationError, TokenError
from gelloforce.studies.models import TLXToken
from gelloforce.studies.service import enroll_participant, withdraw
from gelloforce.studies.tokens import (
    hash_token,
    issue_tlx_token,
    redeem_tlx_token,
    resolve_tlx_token,
    submit_tlx_with_token,
)


@pytest.fixture
def participant(session, study):
    return enroll_participant(session, study, "P01")


def test_only_hash_stored_and_redeem_once(session, participant):
    token = issue_tlx_token(session, participant, "A")
    stored = session.scalars(select(TLXToken.token_hash)).all()
    assert stored == [hash_token(token)] and token not in stored
    assert resolve_tlx_token(session, token)[0] is participant  # peeking does not consume
    p, cond = redeem_tlx_token(session, token)
    assert (p.code, cond.blind_label) == ("P01", "Controller A")
    with pytest.raises(TokenError, match="already used"):
        redeem_tlx_token(session, token)
    with pytest.raises(TokenError, match="unknown"):
        redeem_tlx_token(session, "not-a-token")
    with pytest.raises(TokenError, match="unknown"):
        redeem_tlx_token(session, "")


def test_submit_with_token_is_atomic(session, participant, ratings):
    token = issue_tlx_token(session, participant, "B")
    with pytest.raises(TLXValidationError, match="37"):
        submit_tlx_with_token(session, token, {**ratings, "effort": 37})
    # Refused answers do not burn the link: the corrected form goes through.
    response = submit_tlx_with_token(session, token, ratings)
    assert response.condition.key == "B"
    with pytest.raises(TokenError, match="already used"):
        submit_tlx_with_token(session, token, ratings)
    with pytest.raises(DuplicateSubmissionError):
        issue_tlx_token(session, participant, "B")


def test_expired_and_withdrawn(session, participant):
    t0 = datetime(2026, 1, 1, tzinfo=UTC)
    token = issue_tlx_token(session, participant, "A", ttl_s=60, now=t0)
    assert resolve_tlx_token(session, token, now=t0 + timedelta(seconds=59))[0] is participant
    with pytest.raises(TokenError, match="expired"):
        redeem_tlx_token(session, token, now=t0 + timedelta(seconds=60))
    fresh = issue_tlx_token(session, participant, "A")
    withdraw(session, participant)
    with pytest.raises(TokenError, match="no longer valid"):
        resolve_tlx_token(session, fresh)


def test_a_new_link_supersedes_the_forms_earlier_ones(session, participant, ratings):
    """Issue 30, item 7: "New link" leaves one link that opens the form; the other
    condition's link is untouched; a stored answer closes the form to every link."""
    first = issue_tlx_token(session, participant, "A")
    other = issue_tlx_token(session, participant, "B")
    second = issue_tlx_token(session, participant, "A")
    with pytest.raises(TokenError, match="replaced by a newer one"):
        resolve_tlx_token(session, first)
    with pytest.raises(TokenError, match="replaced by a newer one"):
        submit_tlx_with_token(session, first, ratings)
    assert resolve_tlx_token(session, second)[1].key == "A"
    assert resolve_tlx_token(session, other)[1].key == "B"
    submit_tlx_with_token(session, second, ratings)
    with pytest.raises(TokenError, match="already used"):
        resolve_tlx_token(session, second)


def test_a_form_answered_through_the_library_opens_through_no_link(session, participant, ratings):
    from gelloforce.studies.answers import submit_tlx
    from gelloforce.studies.sessions import condition_of

    token = issue_tlx_token(session, participant, "A")
    submit_tlx(session, participant, condition_of(participant, "A"), ratings)
    with pytest.raises(TokenError, match="already submitted"):
        resolve_tlx_token(session, token)
