"""Statistics for the crossover: Wilcoxon signed-rank, its effect size, Bonferroni, and
the Mann-Whitney U test that compares the two sequences (the period-effect check).

The tests are scipy's; what this module adds is *saying what was done*: which method gave
the p-value, how zero differences were handled, how many pairs were left, and an effect
size with its formula, because "p = 0.06" alone cannot be checked or compared.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Effect size reported with every test (rendered into the Markdown output and docs).
EFFECT_SIZE_FORMULA = (
    "matched-pairs rank-biserial correlation r = (R+ - R-) / (R+ + R-), where R+ and R- "
    "are the sums of the ranks of |d| over the positive and negative non-zero differences "
    "d = second - first (Kerby 2014); r lies in [-1, 1] and r > 0 means the second is higher"
)

ZERO_METHODS: tuple[str, ...] = ("wilcox", "pratt", "zsplit")

#: Largest n for which ties or zeros are handled by enumerating all 2^n sign flips
#: (scipy's ``auto`` rule: 2^13 = 8192 is below its default 9999 resamples).
PERMUTATION_MAX_N = 13

_ZERO_HANDLING = {
    "wilcox": "zero differences dropped before ranking (Wilcoxon; scipy's default)",
    "pratt": "zero differences ranked, then their ranks dropped (Pratt)",
    "zsplit": "zero-difference ranks split between R+ and R- (zsplit)",
}


@dataclass(frozen=True)
class WilcoxonOutcome:
    """One signed-rank test on paired samples, with everything needed to report it."""

    statistic: float
    """scipy's two-sided statistic: min(R+, R-) (for "wilcox"); NaN if not computable."""
    p_value: float
    method: str
    """"exact", "permutation" (exact enumeration of the sign flips: ties or zeros among
    the ranked differences) or "asymptotic" (normal approximation, no continuity
    correction); chosen on the ranked differences, see :func:`choose_method`."""
    zero_method: str
    zero_handling: str
    n_pairs: int
    n_nonzero: int
    r_plus: float
    r_minus: float
    effect_size: float
    """Rank-biserial correlation, see :data:`EFFECT_SIZE_FORMULA`."""

    @property
    def computed(self) -> bool:
        return not math.isnan(self.p_value)


def ranked_differences(d: np.ndarray, zero_method: str = "wilcox") -> np.ndarray:
    """The differences the test ranks: the non-zero ones for ``"wilcox"`` (which drops
    zeros before ranking), all of them for ``"pratt"`` and ``"zsplit"`` (zeros ranked)."""
    return d[d != 0] if zero_method == "wilcox" else d


def choose_method(d: np.ndarray, zero_method: str = "wilcox") -> str:
    """The method for ``d``: scipy's ``method="auto"`` rule (scipy 1.17), applied to the
    differences that are ranked (:func:`ranked_differences`), made explicit and reported.

    With ``"wilcox"`` the zeros are dropped first, so the rule sees only the non-zero
    differences: participants who rated both conditions the same cannot change the
    method, and so cannot change the p-value. (scipy's own ``auto`` counts the zeros it
    then drops, so adding tied pairs could move a test from exact to the normal
    approximation.) On the ranked differences, of count n: the exact null distribution
    when there are no zeros and no tied |d| (n <= 50); exact enumeration of all 2^n sign
    flips (permutation) when n <= 13 with ties or zeros; else the normal approximation
    (without continuity correction, scipy's default).
    """
    ranked = ranked_differences(d, zero_method)
    n = ranked.size
    if n > 50:
        return "asymptotic"
    nonzero = np.abs(ranked[ranked != 0])
    has_zeros = bool(np.any(ranked == 0))
    has_ties = nonzero.size != np.unique(nonzero).size
    if not (has_zeros or has_ties):
        return "exact"
    if n <= PERMUTATION_MAX_N:
        return "permutation"
    return "asymptotic"


def paired_wilcoxon(
    first: Sequence[float], second: Sequence[float], *, zero_method: str = "wilcox"
) -> WilcoxonOutcome:
    """Two-sided Wilcoxon signed-rank test of ``second - first`` (scipy.stats.wilcoxon)."""
    from scipy import stats

    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {ZERO_METHODS}, got {zero_method!r}")
    x = np.asarray(first, dtype=float)
    y = np.asarray(second, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be 1-D of equal length, got {x.shape} and {y.shape}")
    d = y - x  # (n,)
    nonzero = d[d != 0]
    ranks = stats.rankdata(np.abs(nonzero)) if nonzero.size else np.array([])
    r_plus = float(ranks[nonzero > 0].sum())
    r_minus = float(ranks[nonzero < 0].sum())
    effect = (r_plus - r_minus) / (r_plus + r_minus) if nonzero.size else math.nan
    # What is known before the test runs (or without it).
    outcome = functools.partial(
        WilcoxonOutcome,
        zero_method=zero_method,
        zero_handling=_ZERO_HANDLING[zero_method],
        n_pairs=int(d.size),
        n_nonzero=int(nonzero.size),
        r_plus=r_plus,
        r_minus=r_minus,
        effect_size=effect,
    )
    if d.size == 0:
        return outcome(math.nan, math.nan, "not computed (no participant with answers for both)")
    if nonzero.size == 0:
        return outcome(math.nan, math.nan, "not computed (all differences are zero)")
    method = choose_method(d, zero_method)
    # n_resamples=inf: every sign flip is enumerated, so "permutation" is exact as reported.
    scipy_method = (
        stats.PermutationMethod(n_resamples=np.inf) if method == "permutation" else method
    )
    # For "wilcox" scipy gets the non-zero differences only: it would drop the zeros
    # anyway (same statistic and normal approximation), and a permutation then enumerates
    # the 2^n_nonzero sign flips that matter rather than sampling 2^n_pairs.
    result = stats.wilcoxon(
        ranked_differences(d, zero_method),
        zero_method=zero_method,
        method=scipy_method,
        alternative="two-sided",
    )
    return outcome(float(result.statistic), float(result.pvalue), method)


#: Largest number of distinct splits of the two samples for which ties are handled by
#: enumerating every split (the same bound as the signed-rank rule: below scipy's
#: default 9999 resamples, so deterministic, and about a second at most).
MWU_PERMUTATION_MAX_SPLITS = 9999

#: Fewer participants than this in either sample: the two-sample test is not computed.
MWU_MIN_PER_SAMPLE = 2

MWU_EFFECT_SIZE_FORMULA = (
    "rank-biserial correlation r = 2U / (n1 n2) - 1, with U the Mann-Whitney statistic of "
    "the first sample; r lies in [-1, 1] and r > 0 means the first sample tends higher"
)


@dataclass(frozen=True)
class MannWhitneyOutcome:
    """One two-sided Mann-Whitney U test of two independent samples, ready to report."""

    statistic: float
    """U of the first sample (scipy's U1); NaN if not computed."""
    p_value: float
    method: str
    """"exact" (no ties), "permutation" (exact enumeration of every split: ties),
    "asymptotic" (normal approximation with tie and continuity corrections), or a
    "not computed (...)" sentence saying why."""
    n_first: int
    n_second: int
    effect_size: float
    """Rank-biserial correlation, see :data:`MWU_EFFECT_SIZE_FORMULA`."""

    @property
    def computed(self) -> bool:
        return not math.isnan(self.p_value)


def choose_mwu_method(first: np.ndarray, second: np.ndarray) -> str:
    """The method for a Mann-Whitney U test of ``first`` vs ``second``, made explicit.

    Without ties, scipy's ``method="auto"`` rule: the exact distribution of U when either
    sample has at most 8 values, else the normal approximation. With ties the exact
    distribution does not apply (scipy's auto then always takes the normal
    approximation, even for a handful of values): every split of the pooled values is
    enumerated when there are at most :data:`MWU_PERMUTATION_MAX_SPLITS` of them, and
    only larger samples get the normal approximation.
    """
    pooled = np.concatenate([first, second])
    has_ties = pooled.size != np.unique(pooled).size
    if not has_ties:
        return "exact" if min(first.size, second.size) <= 8 else "asymptotic"
    if math.comb(pooled.size, first.size) <= MWU_PERMUTATION_MAX_SPLITS:
        return "permutation"
    return "asymptotic"


def mann_whitney(
    first: Sequence[float],
    second: Sequence[float],
    *,
    names: tuple[str, str] = ("first", "second"),
) -> MannWhitneyOutcome:
    """Two-sided Mann-Whitney U test of two independent samples (scipy.stats.mannwhitneyu).

    Not computed (NaN, with the reason as ``method``, the samples called ``names``) when
    either sample has fewer than :data:`MWU_MIN_PER_SAMPLE` values, or when every value
    is the same (nothing to rank).
    """
    from scipy import stats

    x = np.asarray(first, dtype=float)
    y = np.asarray(second, dtype=float)
    if x.ndim != 1 or y.ndim != 1:
        raise ValueError(f"samples must be 1-D, got {x.shape} and {y.shape}")
    outcome = functools.partial(MannWhitneyOutcome, n_first=int(x.size), n_second=int(y.size))
    if min(x.size, y.size) < MWU_MIN_PER_SAMPLE:
        return outcome(
            math.nan,
            math.nan,
            f"not computed (needs at least {MWU_MIN_PER_SAMPLE} in each group; "
            f"{names[0]}: {x.size}, {names[1]}: {y.size})",
            effect_size=math.nan,
        )
    if np.unique(np.concatenate([x, y])).size == 1:
        return outcome(
            math.nan, math.nan, "not computed (every value is the same)", effect_size=math.nan
        )
    method = choose_mwu_method(x, y)
    scipy_method = (
        stats.PermutationMethod(n_resamples=np.inf) if method == "permutation" else method
    )
    result = stats.mannwhitneyu(x, y, alternative="two-sided", method=scipy_method)
    u = float(result.statistic)
    return outcome(u, float(result.pvalue), method, effect_size=2 * u / (x.size * y.size) - 1)


def bonferroni(p_values: Sequence[float]) -> list[float]:
    """Bonferroni-adjusted p-values, min(1, m * p) with m = len(p_values); NaN stays NaN.

    m is the planned family size (the six subscales) even when a test could not be
    computed: shrinking the family after seeing the data would be anti-conservative.
    """
    m = len(p_values)
    return [p if math.isnan(p) else min(1.0, p * m) for p in p_values]


def mean_sd(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1); sd is NaN for fewer than two values."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return math.nan, math.nan
    sd = float(arr.std(ddof=1)) if arr.size > 1 else math.nan
    return float(arr.mean()), sd
