"""TLX submissions on a real SQLite file: refusals leave the database byte-for-byte unchanged."""

from __future__ import annotations

import sqlite3

import pytest

from gelloforce.studies.answers import submit_feedback, submit_tlx
from gelloforce.studies.errors import (
    DuplicateSubmissionError,
    StudyValidationError,
    TLXValidationError,
)
from gelloforce.studies.service import enroll_participant, withdraw
from gelloforce.studies.tlx import PAIRS


def _dump(db_path) -> list[str]:
    con = sqlite3.connect(db_path)
    try:
        return list(con.iterdump())
    finally:
        con.close()


@pytest.fixture
def participant(session, study):
    return enroll_participant(session, study, "P01")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"mental": 37}, r"mental \(Mental Demand\): 37 is not a multiple of 5"),
        ({"physical": -5}, r"physical \(Physical Demand\): -5 is outside 0-100"),
        ({"performance": 105}, r"performance \(Performance\): 105 is outside 0-100"),
        ({"frustration": None}, r"missing subscale\(s\): frustration"),
    ],
)
def test_refused_values_leave_database_unchanged(
    db_path, session, participant, ratings, change, message
):
    before = _dump(db_path)
    with pytest.raises(TLXValidationError, match=message):
        submit_tlx(session, participant, "A", {**ratings, **change})
    assert _dump(db_path) == before
    assert participant.tlx_responses == []


def test_missing_key_refused(db_path, session, participant, ratings):
    before = _dump(db_path)
    del ratings["temporal"]
    with pytest.raises(TLXValidationError, match="missing subscale.*temporal"):
        submit_tlx(session, participant, "A", ratings)
    assert _dump(db_path) == before


def test_duplicate_submission_refused_first_stands(db_path, session, participant, ratings):
    first = submit_tlx(session, participant, "Controller A", ratings)
    assert first.raw_score == pytest.approx(sum(ratings.values()) / 6)
    before = _dump(db_path)
    with pytest.raises(DuplicateSubmissionError, match="already submitted a TLX for Controller A"):
        submit_tlx(session, participant, "A", {**ratings, "mental": 100})
    assert _dump(db_path) == before
    session.expire_all()
    assert [r.mental for r in participant.tlx_responses] == [ratings["mental"]]


def test_database_constraint_backs_up_validation(session, participant, ratings):
    # Even a caller that bypasses validation cannot store an off-scale rating.
    from sqlalchemy.exc import IntegrityError

    from gelloforce.studies.models import TLXResponse

    cond = participant.study.condition("A")
    session.add(
        TLXResponse(
            participant_id=participant.id,
            condition_id=cond.id,
            raw_score=0,
            **{**ratings, "effort": 37},
        )
    )
    with pytest.raises(IntegrityError):
        session.flush()
    session.rollback()


def test_pairwise_stored_and_weighted_score(session, participant, ratings):
    choices = {pair: pair[0] for pair in PAIRS}
    r = submit_tlx(session, participant, "B", ratings, choices)
    assert len(r.pairwise) == 15
    weights = [5, 4, 3, 2, 1, 0]
    expected = sum(w * ratings[k] for w, k in zip(weights, ratings, strict=True)) / 15
    assert r.weighted_score() == pytest.approx(expected)


def test_bad_pairwise_refused_without_writing(db_path, session, participant, ratings):
    before = _dump(db_path)
    with pytest.raises(TLXValidationError, match="pairwise"):
        submit_tlx(session, participant, "B", ratings, {PAIRS[0]: PAIRS[0][0]})
    assert _dump(db_path) == before


def test_withdrawn_and_foreign_condition_refused(session, study, make_spec, participant, ratings):
    from gelloforce.studies.service import create_study

    other = create_study(session, make_spec("other"))
    with pytest.raises(TLXValidationError, match="another study"):
        submit_tlx(session, participant, other.condition("A"), ratings)
    with pytest.raises(TLXValidationError, match="no condition 'C'"):
        submit_tlx(session, participant, "C", ratings)
    withdraw(session, participant)
    with pytest.raises(TLXValidationError, match="withdrawn"):
        submit_tlx(session, participant, "A", ratings)


def test_feedback_once(session, participant):
    fb = submit_feedback(session, participant, "  The second one felt heavier.  ")
    assert fb.text == "The second one felt heavier."
    with pytest.raises(StudyValidationError, match="already gave feedback"):
        submit_feedback(session, participant, "again")
