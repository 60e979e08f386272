"""Paired statistics for the crossover: Wilcoxon signed-rank, its effect size, Bonferroni.

The test is scipy's; what this module adds is *saying what was done*: which method gave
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
    """"exact", "permutation" (exact enumeration, ties or zeros) or "asymptotic"."""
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


def choose_method(d: np.ndarray) -> str:
    """The method scipy's ``method="auto"`` picks (scipy 1.17), made explicit and reported.

    Exact null distribution when there are no zeros and no tied |d| (n <= 50); exact
    enumeration by permutation when n <= 13 with ties or zeros; else the normal
    approximation (without continuity correction, scipy's default).
    """
    n = d.size
    if n > 50:
        return "asymptotic"
    nonzero = np.abs(d[d != 0])
    has_zeros = bool(np.any(d == 0))
    has_ties = nonzero.size != np.unique(nonzero).size
    if not (has_zeros or has_ties):
        return "exact"
    if n <= 13:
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
    method = choose_method(d)
    scipy_method = stats.PermutationMethod() if method == "permutation" else method
    result = stats.wilcoxon(
        d, zero_method=zero_method, method=scipy_method, alternative="two-sided"
    )
    return outcome(float(result.statistic), float(result.pvalue), method)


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
