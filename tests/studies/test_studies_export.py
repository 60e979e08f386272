"""Long-format CSV export: participant, sequence, period, condition, subscale, value."""

from __future__ import annotations

import csv

from gelloforce.studies.answers import submit_tlx
from gelloforce.studies.export import LONG_COLUMNS, export_long_csv
from gelloforce.studies.schemas import DemographicsSpec
from gelloforce.studies.service import enroll_participant, withdraw


def test_long_csv(session, study, ratings, tmp_path):
    p = enroll_participant(
        session, study, "P01", demographics=DemographicsSpec(age_years=41, gender="f")
    )
    gone = enroll_participant(session, study, "P02")
    first, second = p.sequence
    submit_tlx(session, p, second, ratings | {"mental": 90})
    submit_tlx(session, p, first, ratings)
    submit_tlx(session, gone, "A", ratings)
    withdraw(session, gone)

    out = tmp_path / "out" / "long.csv"
    assert export_long_csv(session, study, out) == 12
    rows = list(csv.DictReader(out.open()))
    assert tuple(rows[0]) == LONG_COLUMNS
    assert {r["participant"] for r in rows} == {"P01"}  # withdrawn left out
    assert [(r["period"], r["condition"]) for r in rows[::6]] == [("1", first), ("2", second)]
    assert all(r["sequence"] == p.sequence for r in rows)
    mental = {r["period"]: r["value"] for r in rows if r["subscale"] == "mental"}
    assert mental == {"1": "55", "2": "90"}
    # Demographics never travel with the answers.
    assert "41" not in out.read_text().split("\n", 1)[0] and "age" not in out.read_text()
