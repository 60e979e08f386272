"""Trial outcomes reach the results: the analysis, the trials CSV and the CLI (issue 30, item 1)."""

from __future__ import annotations

import csv
import io
from datetime import UTC, datetime, timedelta

import pytest

from gelloforce.app.cli import main
from gelloforce.studies.analysis import analyze
from gelloforce.studies.answers import submit_tlx
from gelloforce.studies.service import enroll_participant, withdraw
from gelloforce.studies.sessions import (
    end_practice,
    end_trial,
    record_outcome,
    start_practice,
    start_trial,
)
from gelloforce.studies.trials import TRIAL_COLUMNS, trial_rows, trials_csv

T0 = datetime(2026, 3, 1, 9, 0, tzinfo=UTC)

#: participant -> {condition: (success, task time s)}: B succeeds where A fails for
#: P01-P04, both for P05, neither for P06, A only for P07.
OUTCOMES = {
    "P01": {"A": (False, 80.0), "B": (True, 60.0)},
    "P02": {"A": (False, 90.0), "B": (True, 50.0)},
    "P03": {"A": (False, 70.0), "B": (True, 65.0)},
    "P04": {"A": (False, 85.0), "B": (True, 55.0)},
    "P05": {"A": (True, 40.0), "B": (True, 45.0)},
    "P06": {"A": (False, 120.0), "B": (False, 110.0)},
    "P07": {"A": (True, 30.0), "B": (False, 100.0)},
}


def _run(session, study, code, ratings):
    p = enroll_participant(session, study, code, consent_at=T0)
    for period in (1, 2):
        cond = p.session_for_period(period).condition
        t = T0 + timedelta(minutes=10 * period)
        start_practice(session, p, cond, at=t)
        end_practice(session, p, cond, at=t + timedelta(minutes=2))
        start_trial(session, p, cond, at=t + timedelta(minutes=3))
        end_trial(session, p, cond, at=t + timedelta(minutes=5))
        success, seconds = OUTCOMES[code][cond.key]
        notes = '=HYPERLINK("x")' if code == "P01" else f"{code} {cond.key}"
        record_outcome(session, p, cond, success=success, task_time_s=seconds, notes=notes)
        submit_tlx(session, p, cond, ratings)
    return p


def test_outcomes_are_summarised_per_condition_with_paired_tests(session, study, ratings):
    for code in OUTCOMES:
        _run(session, study, code, ratings)
    withdrawn = enroll_participant(session, study, "P99", consent_at=T0)
    withdraw(session, withdrawn, refill=False)

    trials = analyze(session, study).trials
    assert trials is not None
    assert (trials.a.n_success, trials.a.n_trials) == (2, 7)
    assert (trials.b.n_success, trials.b.n_trials) == (5, 7)
    low, high = trials.b.success_ci
    assert low < 5 / 7 < high and low > 0 and high < 1  # Wilson, inside (0, 1)
    assert (trials.only_a, trials.only_b, trials.n_pairs_success) == (1, 4, 7)
    # Exact McNemar: 4 of 5 discordant pairs favour B, two-sided binomial p = 0.375.
    assert trials.mcnemar_p == pytest.approx(0.375)
    assert trials.a.median_time_s == pytest.approx(80.0)
    assert trials.b.median_time_s == pytest.approx(60.0)
    assert trials.time_test.n_pairs == 7

    text = analyze(session, study).to_markdown()
    assert "## Trial outcomes" in text and "2/7 (29 %" in text and "5/7 (71 %" in text
    assert "exact McNemar p = 0.375" in text


def test_the_trials_csv_has_every_trial_and_defuses_formulas(
    session, study, ratings, tmp_path, db_url
):
    for code in ("P01", "P05"):
        _run(session, study, code, ratings)
    rows = list(csv.DictReader(io.StringIO(trials_csv(trial_rows(session, study)))))
    assert tuple(rows[0]) == TRIAL_COLUMNS
    assert [(r["participant"], r["period"]) for r in rows] == [
        ("P01", "1"),
        ("P01", "2"),
        ("P05", "1"),
        ("P05", "2"),
    ]
    by = {(r["participant"], r["condition"]): r for r in rows}
    assert by[("P01", "B")]["success"] == "1" and by[("P01", "A")]["success"] == "0"
    assert by[("P05", "A")]["task_time_s"] == "40.000"
    assert by[("P01", "A")]["notes"].startswith("'=")  # never run as a formula
    assert by[("P05", "B")]["notes"] == "P05 B"

    session.commit()
    out = tmp_path / "trials.csv"
    assert main(["study", "export", "--db", db_url, study.name, str(out), "--trials"]) == 0
    assert out.read_text(encoding="utf-8") == trials_csv(trial_rows(session, study))
