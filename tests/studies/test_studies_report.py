"""Markdown, CSV and box-plot outputs of the analysis."""

from __future__ import annotations

import csv
import io

import pytest

from gelloforce.studies.analysis import analyze
from gelloforce.studies.answers import submit_tlx
from gelloforce.studies.report import CSV_COLUMNS
from gelloforce.studies.service import enroll_participant
from gelloforce.studies.stats import EFFECT_SIZE_FORMULA


@pytest.fixture
def result(session, study, ratings):
    for i in range(6):
        p = enroll_participant(session, study, f"P{i}")
        submit_tlx(session, p, "A", ratings)
        submit_tlx(session, p, "B", ratings | {"physical": 40 + 5 * i, "mental": 10 * i})
    return analyze(session, study)


def test_markdown_has_table_two_and_methods(result):
    md = result.to_markdown()
    assert "| Subscale | A: Controller A | B: Controller B |" in md
    assert "| Mental Demand | 55.0 ± 0.0 |" in md
    assert "B = Controller B (fp, k_f = 0.3)" in md
    assert EFFECT_SIZE_FORMULA in md
    assert "Bonferroni" in md and "zero differences dropped" in md
    assert "## Order effect" in md


def test_csv_has_every_subscale_at_full_precision(result, tmp_path):
    text = result.to_csv(tmp_path / "a.csv")
    assert (tmp_path / "a.csv").read_text() == text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [r["subscale"] for r in rows][:6] == [
        "mental",
        "physical",
        "temporal",
        "performance",
        "effort",
        "frustration",
    ]
    physical = rows[1]
    assert float(physical["mean_b"]) == pytest.approx(52.5)
    # One zero difference (i = 0), dropped: 5 distinct non-zero |d|, the exact table.
    assert physical["method"] == "exact" and physical["n_nonzero"] == "5"
    assert float(physical["p_bonferroni"]) == pytest.approx(
        min(1.0, 6 * float(physical["p_value"]))
    )


def test_boxplot_png(result, tmp_path):
    path = result.boxplot(tmp_path / "plots" / "tlx.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 10_000
