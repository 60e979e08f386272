"""The study analysis end to end on a real database: the hand-computed case, exclusions, order."""

from __future__ import annotations

import math

import pytest

from gelloforce.studies.analysis import analyze
from gelloforce.studies.answers import submit_tlx
from gelloforce.studies.service import create_study, enroll_participant, withdraw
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


# Deterministic crossover data for the period-effect check: 12 participants (the
# allocation table of the fixture's seed gives 6 AB and 6 BA), a subject level each and
# noise per period in steps of 5. Both noise columns sum to 5, so with 6 per sequence the
# estimate (mean A - B in BA - mean A - B in AB) / 2 is exactly the planted period effect.
SUBJECT = [0, 10, -10, 5, -5, 15, 20, -15, 0, 10, -5, 5]
NOISE = {
    1: [5, -5, 0, 10, -10, 0, 5, -5, 10, 0, -10, 5],
    2: [-5, 0, 5, -10, 5, 10, 0, -5, -10, 5, 0, 10],
}


def _crossover(session, study, ratings, *, period_effect, treatment_effect, n=12):
    """Enrol ``n`` participants; effort = 40 + subject + noise + the planted effects."""
    for i in range(n):
        p = enroll_participant(session, study, f"P{i:02d}")
        for period, cond in enumerate(p.sequence, start=1):
            effort = (
                40
                + SUBJECT[i]
                + NOISE[period][i]
                + period_effect * (period == 2)
                + treatment_effect * (cond == "B")
            )
            submit_tlx(session, p, cond, ratings | {"effort": effort})
    return analyze(session, study)


@pytest.mark.parametrize("treatment_effect", [0, 20])
def test_period_effect_detected_with_or_without_a_treatment_effect(
    session, study, ratings, treatment_effect
):
    """A period effect of 10 is found whatever the treatment effect. The old check, a
    signed-rank test of period 2 - period 1 pooled over both sequences, carried the
    treatment effect (+20 in one sequence, -20 in the other) as noise: on this data it
    gave p = 0.21 with the treatment effect of 20."""
    result = _crossover(
        session, study, ratings, period_effect=10, treatment_effect=treatment_effect
    )
    assert (result.n_sequence_ab, result.n_sequence_ba) == (6, 6)
    effort = next(r for r in result.order_rows if r.key == "effort")
    assert effort.period_effect == pytest.approx(10.0)
    assert effort.mean_diff_ba - effort.mean_diff_ab == pytest.approx(2 * 10.0)
    t = effort.test
    assert (t.n_first, t.n_second) == (6, 6)
    # Tied differences, C(12, 6) = 924 splits: enumerated, the p-value is exact.
    assert t.method == "permutation"
    assert t.p_value == pytest.approx(18 / 924, rel=1e-12)
    assert t.p_value < 0.05 and t.effect_size > 0
    # Nothing planted in the other subscales: not computed rather than p = 1.
    mental = next(r for r in result.order_rows if r.key == "mental")
    assert "not computed" in mental.test.method
    md = result.to_markdown()
    assert "Mann–Whitney U" in md and "nan" not in md.lower()
    assert "| Effort | " in md and "| 0.019 | 0.81 | permutation |" in md


def test_treatment_effect_alone_is_not_a_period_effect(session, study, ratings):
    result = _crossover(session, study, ratings, period_effect=0, treatment_effect=20)
    effort = next(r for r in result.order_rows if r.key == "effort")
    assert effort.period_effect == pytest.approx(0.0)
    assert effort.test.p_value > 0.5
    # ... while the condition comparison sees it.
    condition = next(r for r in result.rows if r.key == "effort")
    assert condition.test.p_value < 0.05 and condition.test.effect_size == 1.0


def test_period_check_with_too_few_in_a_sequence_says_so(session, study, ratings):
    # The fixture's allocation table starts BA, AB, BA: one AB participant only.
    result = _crossover(session, study, ratings, period_effect=10, treatment_effect=0, n=3)
    assert (result.n_sequence_ab, result.n_sequence_ba) == (1, 2)
    effort = next(r for r in result.order_rows if r.key == "effort")
    reason = "not computed (needs at least 2 in each group; BA: 2, AB: 1)"
    assert effort.test.method == reason and not effort.test.computed
    md = result.to_markdown()
    assert reason in md and "nan" not in md.lower()


def test_period_check_with_one_participant_does_not_crash(session, make_spec, ratings):
    # One participant: no sd, one sequence empty, so no estimate either; still no NaN shown.
    solo = create_study(session, make_spec("solo"))
    lone = enroll_participant(session, solo, "LONE")
    submit_tlx(session, lone, "A", ratings)
    submit_tlx(session, lone, "B", ratings | {"effort": 70})
    result = analyze(session, solo)
    effort = next(r for r in result.order_rows if r.key == "effort")
    assert "not computed (needs at least 2 in each group" in effort.test.method
    assert math.isnan(effort.period_effect)
    md = result.to_markdown()
    assert "nan" not in md.lower()
    assert f"| {effort.title} | " in md
