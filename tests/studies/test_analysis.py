"""The study analysis end to end on a real database: the hand-computed case, exclusions, order."""

from __future__ import annotations

import pytest

from gelloforce.studies.analysis import analyze
from gelloforce.studies.answers import submit_tlx
from gelloforce.studies.service import enroll_participant, withdraw
from gelloforce.studies.tlx import PAIRS, SUBSCALE_KEYS

# Same hand case as test_stats: R+ = 19 over 13 non-zero differences, 7 zeros.
HAND_D = [1, 2, 3, 13] + [-k for k in range(4, 13)] + [0] * 7


def _answers(session, study, rows, pairwise=False):
    """Enrol one participant per (a_ratings, b_ratings) and submit both TLX answers."""
    people = []
    for i, (a, b) in enumerate(rows):
        p = enroll_participant(session, study, f"P{i:02d}")
        choices = {pair: pair[0] for pair in PAIRS} if pairwise else None
        submit_tlx(session, p, "A", a, choices)
        submit_tlx(session, p, "B", b, choices)
        people.append(p)
    return people


def _hand_rows():
    rows = []
    for d in HAND_D:
        base_a = 20 if d >= 0 else 70
        a = dict.fromkeys(SUBSCALE_KEYS, 50) | {"mental": base_a}
        b = dict.fromkeys(SUBSCALE_KEYS, 50) | {"mental": base_a + 5 * d}
        rows.append((a, b))
    return rows


def test_reproduces_hand_computed_case(session, study):
    _answers(session, study, _hand_rows())
    result = analyze(session, study)
    assert result.n_pairs == 20
    mental = next(r for r in result.rows if r.key == "mental")
    assert mental.test.statistic == 19.0
    # Zeros dropped, 13 distinct |d|: exact, 279 of 2^13 sign patterns have R+ <= 19.
    assert mental.test.method == "exact"
    assert mental.test.p_value == pytest.approx(2 * 279 / 8192, rel=1e-12)
    assert mental.test.n_nonzero == 13 and mental.test.zero_method == "wilcox"
    assert mental.p_bonferroni == pytest.approx(min(1.0, 6 * mental.test.p_value))
    # Subscales with no differences are reported as not computed, not as p = 1.
    physical = next(r for r in result.rows if r.key == "physical")
    assert physical.test.n_nonzero == 0 and "not computed" in physical.test.method
    assert [r.key for r in result.rows] == [*SUBSCALE_KEYS, "raw_tlx"]
    assert result.n_sequence_ab + result.n_sequence_ba == 20
    # Table II layout: mean ± sd per condition.
    assert mental.mean_b - mental.mean_a == pytest.approx(5 * sum(HAND_D) / 20)


def test_withdrawn_and_incomplete_excluded_weighted_reported(session, study, ratings):
    people = _answers(session, study, [(ratings, ratings | {"mental": 100})] * 4, pairwise=True)
    withdraw(session, people[0])
    lone = enroll_participant(session, study, "HALF")
    submit_tlx(session, lone, "A", ratings)
    result = analyze(session, study)
    assert (result.n_pairs, result.n_excluded) == (3, 2)
    assert [r.key for r in result.rows][-1] == "weighted_tlx"
    weighted = result.rows[-1]
    # mental has weight 5 of 15: +45 on mental moves the weighted score by 15.
    assert weighted.mean_b - weighted.mean_a == pytest.approx(15.0)
    assert weighted.p_bonferroni is None


def test_order_effect_by_period(session, study, ratings):
    # Whatever the condition, the second period is rated 20 higher on effort.
    people = []
    for i in range(8):
        p = enroll_participant(session, study, f"P{i}")
        first, second = p.sequence
        submit_tlx(session, p, first, ratings)
        submit_tlx(session, p, second, ratings | {"effort": ratings["effort"] + 20})
        people.append(p)
    result = analyze(session, study)
    effort = next(r for r in result.order_rows if r.key == "effort")
    assert effort.mean_p2 - effort.mean_p1 == pytest.approx(20.0)
    assert effort.test.effect_size == 1.0
    # Balanced AB/BA: the period effect cancels in the condition comparison.
    cond_effort = next(r for r in result.rows if r.key == "effort")
    assert cond_effort.mean_a == cond_effort.mean_b
