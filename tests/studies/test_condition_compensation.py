"""A study condition can switch leader compensation on (issue 17), so studies can compare it."""

from __future__ import annotations

import pytest

from gelloforce.studies.errors import StudyValidationError
from gelloforce.studies.schemas import ConditionSpec
from gelloforce.studies.service import create_study


def test_compensation_is_stored_per_condition(session, make_spec):
    spec = make_spec(
        "comp-vs-plain",
        conditions=(
            ConditionSpec("A", "Controller A", "fp", 0.015),
            ConditionSpec("B", "Controller B", "fp", 0.015, compensation=True),
        ),
    )
    study = create_study(session, spec)
    session.commit()
    by_key = {c.key: c for c in study.conditions}
    assert by_key["A"].compensation is False
    assert by_key["B"].compensation is True


def test_compensation_defaults_off_and_must_be_a_bool():
    assert ConditionSpec("A", "Controller A", "none", 0.0).compensation is False
    with pytest.raises(StudyValidationError, match="compensation"):
        ConditionSpec("A", "Controller A", "none", 0.0, compensation="yes")  # type: ignore[arg-type]


def test_a_label_naming_compensation_would_unblind():
    with pytest.raises(StudyValidationError, match="reveals"):
        ConditionSpec("B", "Gravity compensated", "fp", 0.015, compensation=True)


def test_the_report_names_which_condition_had_compensation(session, make_spec, ratings):
    """Two conditions that differ only in compensation must not read alike in the report."""
    from gelloforce.studies.analysis import analyze
    from gelloforce.studies.answers import submit_tlx
    from gelloforce.studies.service import enroll_participant

    spec = make_spec(
        "comp-report",
        conditions=(
            ConditionSpec("A", "Controller A", "fp", 0.015),
            ConditionSpec("B", "Controller B", "fp", 0.015, compensation=True),
        ),
    )
    study = create_study(session, spec)
    for i in range(3):
        p = enroll_participant(session, study, f"P{i}")
        submit_tlx(session, p, "A", ratings)
        submit_tlx(session, p, "B", ratings | {"physical": 30 + 5 * i})
    md = analyze(session, study).to_markdown()
    assert "- A = Controller A (fp, k_f = 0.015)\n" in md
    assert "- B = Controller B (fp, k_f = 0.015, leader compensation)\n" in md
