"""Results page, Table II JSON/CSV, long export and plots (app/web/routes/api/results.py)."""

from __future__ import annotations

import csv
import io

from fastapi.testclient import TestClient

from tests.app.conftest import TLX_KEYS, run_session, study_body


def _complete_study(client: TestClient, n: int) -> int:
    sid = client.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    for i in range(n):
        pid = client.post(f"/api/studies/{sid}/participants", json={"code": f"P{i:02d}"}).json()[
            "id"
        ]
        ratings = {1: {k: 10 + 5 * (i % 3) for k in TLX_KEYS}, 2: {k: 50 + 5 * i for k in TLX_KEYS}}
        run_session(client, pid, ratings)
    return sid


def test_results_and_exports_after_two_participants(authed: TestClient) -> None:
    sid = _complete_study(authed, 2)
    result = authed.get(f"/api/studies/{sid}/results").json()
    assert result["n_pairs"] == 2 and result["n_sequence_ab"] + result["n_sequence_ba"] == 2
    assert [r["key"] for r in result["rows"]][:6] == list(TLX_KEYS)
    page = authed.get(f"/studies/{sid}/results")
    assert page.status_code == 200 and "Mental Demand" in page.text and "Bonferroni" in page.text
    rows = list(csv.DictReader(io.StringIO(authed.get(f"/api/studies/{sid}/export.csv").text)))
    assert len(rows) == 2 * 2 * 6 and set(rows[0]) == {
        "participant",
        "sequence",
        "period",
        "condition",
        "subscale",
        "value",
    }
    table = authed.get(f"/api/studies/{sid}/results.csv")
    assert table.headers["content-type"].startswith("text/csv") and "mental" in table.text
    png = authed.get(f"/api/studies/{sid}/boxplot.png")
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
    # Trial outcomes: in the JSON, on the page and as their own CSV (issue 30, item 1).
    trials = result["trials"]
    assert trials["a"]["n_success"] == trials["a"]["n_trials"] == 2
    assert trials["b"]["n_success"] == trials["b"]["n_trials"] == 2
    assert 'id="trial-outcomes"' in page.text and "2/2 (100 %" in page.text
    per_trial = list(csv.DictReader(io.StringIO(authed.get(f"/api/studies/{sid}/trials.csv").text)))
    assert len(per_trial) == 4 and {r["success"] for r in per_trial} == {"1"}
    assert {r["notes"] for r in per_trial} == {"ok"}
    assert authed.get("/api/studies/999/trials.csv").status_code == 404


def test_empty_study_has_results_but_no_plot(authed: TestClient) -> None:
    sid = authed.post("/api/studies", json=study_body()).json()["id"]
    assert authed.get(f"/api/studies/{sid}/results").json()["n_pairs"] == 0
    assert authed.get(f"/studies/{sid}/results").status_code == 200
    assert authed.get(f"/api/studies/{sid}/boxplot.png").status_code == 404


def test_labels_with_dollars_and_backslashes_plot_as_plain_text(authed: TestClient) -> None:
    """A label matplotlib would parse as mathtext (``$\\badmacro$``) once made the plot 500."""
    body = study_body(
        name="Cost $5 \\ study",
        condition_a={"blind_label": "$\\badmacro$", "feedback_law": "none", "k_f": 0.0},
        condition_b={"blind_label": "B $x^2$ \\", "feedback_law": "fp", "k_f": 0.02},
    )
    sid = authed.post("/api/studies", json=body).json()["id"]
    for i in range(2):
        pid = authed.post(f"/api/studies/{sid}/participants", json={"code": f"P{i}"}).json()["id"]
        run_session(authed, pid, {1: dict.fromkeys(TLX_KEYS, 20), 2: dict.fromkeys(TLX_KEYS, 60)})
    png = authed.get(f"/api/studies/{sid}/boxplot.png")
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"


def test_labels_from_the_whole_unicode_range_never_give_a_5xx(authed: TestClient) -> None:
    """Issue 28 (schemathesis must-show): labels and names drawn from the full Unicode
    range, with ``$`` and ``\\`` mixed in, through creation, the study and results pages,
    the plot and every export: refused with a 4xx or shown, never a 5xx."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    text = st.text(
        alphabet=st.characters(min_codepoint=0, max_codepoint=0x10FFFF, exclude_categories=("Cs",)),
        min_size=1,
        max_size=24,
    ).map(lambda s: f"${s}\\")
    seen: list[int] = []

    @given(name=text, a=text, b=text)
    @settings(
        max_examples=15, deadline=None, database=None, suppress_health_check=list(HealthCheck)
    )
    def check(name: str, a: str, b: str) -> None:
        body = study_body(
            name=name,
            condition_a={"blind_label": a, "feedback_law": "none", "k_f": 0.0},
            condition_b={"blind_label": b, "feedback_law": "fp", "k_f": 0.01},
        )
        created = authed.post("/api/studies", json=body)
        assert created.status_code < 500, created.text
        seen.append(created.status_code)
        if created.status_code != 201:
            return
        sid = created.json()["id"]
        pid = authed.post(f"/api/studies/{sid}/participants", json={"code": "P0"}).json()["id"]
        run_session(authed, pid, {1: dict.fromkeys(TLX_KEYS, 20), 2: dict.fromkeys(TLX_KEYS, 60)})
        for url in (
            f"/studies/{sid}",
            f"/studies/{sid}/results",
            f"/api/studies/{sid}/results",
            f"/api/studies/{sid}/boxplot.png",
            f"/api/studies/{sid}/export.csv",
            f"/api/studies/{sid}/results.csv",
            f"/api/studies/{sid}/trials.csv",
            "/studies",
        ):
            resp = authed.get(url)
            assert resp.status_code < 500, (url, resp.status_code, resp.text[:300])

    check()
    assert 201 in seen  # some labels were accepted and went all the way through
