"""Wilcoxon signed-rank reporting, effect size and Bonferroni against hand computations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from gelloforce.studies.stats import (
    bonferroni,
    choose_method,
    mann_whitney,
    mean_sd,
    paired_wilcoxon,
)

# 20 pairs: 13 non-zero differences with ranks 1..13, R+ = 1+2+3+13 = 19, R- = 72; 7 zeros.
HAND_D = [1, 2, 3, 13] + [-k for k in range(4, 13)] + [0] * 7


def _exact_two_sided_p(r_plus: int, n: int) -> float:
    """Exact two-sided signed-rank p by enumerating all 2^n sign patterns of ranks 1..n."""
    sums = [sum(k + 1 for k in range(n) if mask >> k & 1) for mask in range(1 << n)]
    low = sum(s <= r_plus for s in sums)
    high = sum(s >= r_plus for s in sums)
    return min(1.0, 2 * min(low, high) / 2**n)


def test_hand_computed_case():
    first = [50] * 20
    second = [50 + 5 * d for d in HAND_D]
    out = paired_wilcoxon(first, second)
    assert out.statistic == 19.0
    assert (out.r_plus, out.r_minus) == (19.0, 72.0)
    assert (out.n_pairs, out.n_nonzero) == (20, 13)
    assert out.zero_method == "wilcox" and "dropped" in out.zero_handling
    # The zeros are dropped, leaving 13 distinct |d|: the exact null distribution of n = 13
    # (279 of the 8192 sign patterns have R+ <= 19), not the normal approximation that
    # scipy's auto rule picks when it counts the 7 zeros (n = 20: z = -1.852, p = 0.064).
    assert out.method == "exact"
    assert out.p_value == pytest.approx(_exact_two_sided_p(19, 13), rel=1e-12)
    assert out.p_value == pytest.approx(2 * 279 / 8192, rel=1e-12)
    assert out.effect_size == pytest.approx((19 - 72) / 91)


def test_hand_computed_normal_approximation():
    # 14 non-zero differences with one tie (|d| = 2 twice), so too many for enumeration:
    # normal approximation with the tie correction, no continuity correction.
    d = [1, 2, -2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, -13] + [0] * 3
    out = paired_wilcoxon([0] * len(d), d)
    assert out.method == "asymptotic" and out.n_nonzero == 14
    # Ranks: 1, 2.5, 2.5, 4..14 over |d| = 1, 2, 2, 3..13; R- = 2.5 + 14 = 16.5.
    assert out.r_minus == 16.5 and out.statistic == 16.5
    n = 14
    var = n * (n + 1) * (2 * n + 1) / 24 - (2**3 - 2) / 48
    z = (16.5 - n * (n + 1) / 4) / math.sqrt(var)
    assert out.p_value == pytest.approx(2 * stats.norm.sf(abs(z)), rel=1e-9)


def test_matches_scipy_on_the_nonzero_differences():
    nonzero = [d for d in HAND_D if d]
    assert paired_wilcoxon([0] * 20, HAND_D).p_value == stats.wilcoxon(nonzero).pvalue


@pytest.mark.parametrize("n_zero", [0, 5, 8, 9, 20, 60])
def test_zero_pairs_do_not_change_the_p_value(n_zero):
    """Pairs rated the same under both conditions are dropped by "wilcox": however many
    there are, the test is the same. scipy's auto rule counted them: 5 non-zero
    differences with 5 zeros gave the exact p = 0.0625, with 9 zeros (n = 14) the normal
    approximation's p = 0.043, below 0.05."""
    d = [5, 10, 15, 20, 25] + [0] * n_zero
    out = paired_wilcoxon([0] * len(d), d)
    assert out.method == "exact"
    assert out.p_value == pytest.approx(0.0625, rel=1e-12)
    assert out.p_value == stats.wilcoxon([5, 10, 15, 20, 25], method="exact").pvalue
    assert (out.n_pairs, out.n_nonzero) == (len(d), 5)


def test_ties_among_the_nonzero_differences_enumerated_exactly():
    # |d| = 5 twice: the exact table does not apply, the 2^6 sign flips are enumerated.
    # Ranks 1.5, 1.5, 3, 4, 5, 6, all positive: only the all-positive pattern (and its
    # mirror) is as extreme, p = 2 / 64, whatever the number of zero pairs.
    for n_zero in (0, 9, 40):
        d = [5, 5, 15, 20, 25, 30] + [0] * n_zero
        out = paired_wilcoxon([0] * len(d), d)
        assert out.method == "permutation"
        assert out.p_value == pytest.approx(2 / 64, rel=1e-12)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(-6, 6), min_size=2, max_size=25))
def test_explicit_method_equals_scipy_auto_on_the_ranked_differences(d):
    if not any(d):
        assert math.isnan(paired_wilcoxon([0] * len(d), d).p_value)
        return
    ours = paired_wilcoxon([0] * len(d), d)
    theirs = stats.wilcoxon([x for x in d if x])  # "wilcox" ranks the non-zero ones only
    assert ours.statistic == pytest.approx(float(theirs.statistic))
    assert ours.p_value == pytest.approx(float(theirs.pvalue), rel=1e-9)
    assert -1 <= ours.effect_size <= 1


@pytest.mark.parametrize("zero_method", ["pratt", "zsplit"])
@pytest.mark.parametrize("d", [HAND_D, [0, 0, 3, -1, 4, 4, 6], [0, 1, 2, 3, 4]])
def test_pratt_and_zsplit_rank_every_pair_as_scipy_auto(zero_method, d):
    # These rank the zeros too: the rule sees every pair, as scipy's auto does.
    ours = paired_wilcoxon([0] * len(d), d, zero_method=zero_method)
    theirs = stats.wilcoxon(d, zero_method=zero_method)
    assert ours.method == ("asymptotic" if len(d) > 13 else "permutation")
    assert ours.p_value == pytest.approx(float(theirs.pvalue), rel=1e-9)


def test_method_choice():
    assert choose_method(np.array([1, 2, 3, -4, 5.0])) == "exact"
    assert choose_method(np.array([1, 1, 3, -4, 5.0])) == "permutation"
    # Zeros are dropped before the rule ("wilcox"), kept for "pratt".
    assert choose_method(np.array(HAND_D, dtype=float)) == "exact"
    assert choose_method(np.array(HAND_D, dtype=float), "pratt") == "asymptotic"
    assert choose_method(np.array([1, 2, 3, 0.0]), "zsplit") == "permutation"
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


def _u(x, y):
    """Mann-Whitney U of x by counting: pairs with x above y, ties counted half."""
    return sum((a > b) + 0.5 * (a == b) for a in x for b in y)


def test_mann_whitney_exact_without_ties():
    out = mann_whitney([1, 2, 3], [4, 5, 6])
    # U = 0: the most extreme of the C(6, 3) = 20 splits, as is its mirror: p = 2 / 20.
    assert (out.method, out.statistic) == ("exact", 0.0)
    assert out.p_value == pytest.approx(0.1, rel=1e-12)
    assert out.effect_size == -1.0 and (out.n_first, out.n_second) == (3, 3)


def test_mann_whitney_ties_enumerated_over_every_split():
    first = [-5, 0, 0, 5, 10, 10, 15]
    second = [-10, -5, -5, 0, 5, -15]
    out = mann_whitney(first, second)
    assert out.method == "permutation"
    pooled = first + second
    u_obs = _u(first, second)
    us = []
    for idx in itertools.combinations(range(len(pooled)), len(first)):
        chosen = set(idx)
        us.append(
            _u([pooled[i] for i in idx], [v for i, v in enumerate(pooled) if i not in chosen])
        )
    low = sum(u <= u_obs for u in us) / len(us)
    high = sum(u >= u_obs for u in us) / len(us)
    assert out.statistic == u_obs
    assert out.p_value == pytest.approx(min(1.0, 2 * min(low, high)), rel=1e-12)
    assert out.effect_size == pytest.approx(2 * u_obs / (7 * 6) - 1)


def test_mann_whitney_normal_approximation_for_large_tied_groups():
    first = [5 * (i % 7) for i in range(12)]
    second = [5 * (i % 5) for i in range(12)]
    out = mann_whitney(first, second)
    assert out.method == "asymptotic"  # C(24, 12) splits: too many to enumerate
    n1 = n2 = 12
    pooled = np.array(first + second)
    _, counts = np.unique(pooled, return_counts=True)
    var = n1 * n2 / 12 * ((n1 + n2 + 1) - (counts**3 - counts).sum() / ((n1 + n2) * (n1 + n2 - 1)))
    u = _u(first, second)
    z = (abs(u - n1 * n2 / 2) - 0.5) / math.sqrt(var)  # continuity correction
    assert out.statistic == u
    assert out.p_value == pytest.approx(2 * stats.norm.sf(z), rel=1e-9)


def test_mann_whitney_not_computed_says_why():
    small = mann_whitney([1.0, 2.0], [3.0], names=("BA", "AB"))
    assert small.method == "not computed (needs at least 2 in each group; BA: 2, AB: 1)"
    assert math.isnan(small.p_value) and math.isnan(small.effect_size) and not small.computed
    empty = mann_whitney([], [1.0, 2.0])
    assert "first: 0, second: 2" in empty.method
    same = mann_whitney([5.0, 5.0], [5.0, 5.0, 5.0])
    assert same.method == "not computed (every value is the same)"
