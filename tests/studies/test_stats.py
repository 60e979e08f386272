"""Wilcoxon signed-rank reporting, effect size and Bonferroni against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from gelloforce.studies.stats import bonferroni, choose_method, mean_sd, paired_wilcoxon

# 20 pairs: 13 non-zero differences with ranks 1..13, R+ = 1+2+3+13 = 19, R- = 72; 7 zeros.
HAND_D = [1, 2, 3, 13] + [-k for k in range(4, 13)] + [0] * 7


def test_hand_computed_case():
    first = [50] * 20
    second = [50 + 5 * d for d in HAND_D]
    out = paired_wilcoxon(first, second)
    assert out.statistic == 19.0
    assert (out.r_plus, out.r_minus) == (19.0, 72.0)
    assert (out.n_pairs, out.n_nonzero) == (20, 13)
    assert out.zero_method == "wilcox" and "dropped" in out.zero_handling
    assert out.method == "asymptotic"
    # Normal approximation by hand: n = 13, mean 45.5, var = 13*14*27/24 = 204.75, no correction.
    z = (19 - 45.5) / math.sqrt(204.75)
    assert out.p_value == pytest.approx(2 * stats.norm.sf(abs(z)), rel=1e-9)
    assert out.p_value == pytest.approx(0.064, abs=5e-4)
    assert out.effect_size == pytest.approx((19 - 72) / 91)


def test_matches_scipy_default():
    assert paired_wilcoxon([0] * 20, HAND_D).p_value == stats.wilcoxon(HAND_D).pvalue


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(-6, 6), min_size=2, max_size=25))
def test_explicit_method_equals_scipy_auto(d):
    if not any(d):
        assert math.isnan(paired_wilcoxon([0] * len(d), d).p_value)
        return
    ours = paired_wilcoxon([0] * len(d), d)
    theirs = stats.wilcoxon(d)
    assert ours.statistic == pytest.approx(float(theirs.statistic))
    assert ours.p_value == pytest.approx(float(theirs.pvalue), rel=1e-9)
    assert -1 <= ours.effect_size <= 1


def test_method_choice():
    assert choose_method(np.array([1, 2, 3, -4, 5.0])) == "exact"
    assert choose_method(np.array([1, 1, 3, -4, 5.0])) == "permutation"
    assert choose_method(np.array(HAND_D, dtype=float)) == "asymptotic"
    assert choose_method(np.arange(1, 60, dtype=float)) == "asymptotic"


def test_all_zero_differences_not_computed():
    out = paired_wilcoxon([10, 20], [10, 20])
    assert math.isnan(out.p_value) and out.n_nonzero == 0 and "not computed" in out.method


def test_bonferroni_and_mean_sd():
    assert bonferroni([0.01, 0.2, 0.5]) == pytest.approx([0.03, 0.6, 1.0])
    adj = bonferroni([0.01, math.nan])
    assert adj[0] == pytest.approx(0.02) and math.isnan(adj[1])
    assert mean_sd([2, 4, 4, 4, 5, 5, 7, 9]) == pytest.approx((5.0, math.sqrt(32 / 7)))
    with pytest.raises(ValueError, match="equal length"):
        paired_wilcoxon([1, 2], [1])


def test_no_pairs_and_all_zero_differences_say_different_things() -> None:
    """Issue 30 item 19: a study with no complete pair is not a study whose differences
    are all zero."""
    empty = paired_wilcoxon([], [])
    assert empty.method == "not computed (no participant with answers for both)"
    assert empty.n_pairs == 0
    ties = paired_wilcoxon([1.0, 2.0], [1.0, 2.0])
    assert ties.method == "not computed (all differences are zero)" and ties.n_pairs == 2
