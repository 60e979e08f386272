"""Table I's statistics, with the training seed as the unit of replication.

The rollouts of one trained policy are not independent replicates of "position+force
ACT": they share one network, one initialisation, one train/validation split. What the
experiment replicates is the training seed. So (docs/learning.md, "Statistics"):

- each cell is the mean over training seeds of the per-seed success rate, with a 95 %
  t interval over the seeds (with one seed there is no between-seed spread to measure:
  the interval is then a Wilson interval on the rollouts, labelled rollout-level);
- the comparison of the first two input sets is a Cochran-Mantel-Haenszel test
  stratified by training seed (one 2x2 table per seed), with the pooled (Mantel-Haenszel)
  odds ratio and its interval, and the per-seed difference in success rate (second
  minus first) with its mean and t interval;
- Fisher's exact test on the rollouts pooled over seeds is kept for comparison with the
  earlier tables, and labelled as what it is: it treats rollouts as independent.

:func:`power` gives the chance that the table's test detects a stated pair of success
rates with a given design, by simulation.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import TypedDict

import numpy as np

#: Successes and rollouts of one trained policy (one training seed).
Counts = tuple[int, int]

CONFIDENCE = 0.95
ALPHA = 0.05
#: Draws of the power simulation: its standard error is at most 0.011 at 2000.
POWER_DRAWS = 2000
#: ``seed_interval``: the table's seed-level answer, the 95 % interval of the mean
#: per-seed difference excluding 0 (a t interval over seeds; Newcombe's where the seeds
#: show no spread); ``cmh`` and ``fisher`` are rollout-level.
TESTS = ("cmh", "fisher", "seed_interval")
SEED_INTERVAL = "t interval over training seeds"
ROLLOUT_INTERVAL = "Wilson interval over rollouts (1 training seed: rollout-level)"
#: Every seed had the same rate (e.g. every rollout succeeded): the t interval would be
#: [mean, mean], a certainty 3 x 15 rollouts cannot give. The pooled rollouts' interval
#: is what is left to say, and it is labelled for what it is.
NO_SPREAD_INTERVAL = (
    "Wilson interval over the pooled rollouts (every seed the same rate: no spread "
    "between seeds to measure; rollout-level)"
)
NO_SPREAD_DIFFERENCE = (
    "Newcombe interval over the pooled rollouts (every seed the same difference: no "
    "spread between seeds to measure; rollout-level)"
)
POOLED_FISHER_NOTE = "pooled over seeds (treats rollouts as independent)"


class Cell(TypedDict):
    """One Table I cell (:func:`summarise_cell`), as the report's JSON holds it."""

    seeds: int
    successes: int
    rollouts: int
    per_seed_rate: list[float]
    per_seed_counts: list[list[int]]
    mean_rate: float
    std_rate: float
    ci_low: float
    ci_high: float
    interval: str
    confidence: float


class SeedDifference(TypedDict):
    """:func:`seed_difference`: ``b`` minus ``a`` per seed (interval None with 1 seed)."""

    per_seed: list[float]
    mean: float
    ci_low: float | None
    ci_high: float | None
    interval: str


class CmhTest(TypedDict):
    """:func:`cmh_test` (None: no information, or not finite)."""

    test: str
    statistic: float | None
    p_value: float | None
    odds_ratio: float | None
    odds_ratio_ci_low: float | None
    odds_ratio_ci_high: float | None
    continuity_correction: bool
    strata: int


class PooledFisher(TypedDict):
    """:func:`pooled_fisher`."""

    test: str
    note: str
    successes_a: int
    rollouts_a: int
    successes_b: int
    rollouts_b: int
    odds_ratio: float | None
    p_value: float


class Comparison(TypedDict):
    """Input set ``b`` against ``a`` in one task."""

    a: str
    b: str
    cmh: CmhTest
    difference: SeedDifference
    fisher_pooled: PooledFisher


class TaskStatistics(TypedDict):
    """One task's entry of :func:`table_statistics`."""

    cells: dict[str, Cell]
    comparison: Comparison | None


class DesignPower(TypedDict):
    """:func:`design_power`: the report's power entry."""

    rates: list[float]
    seeds: int
    rollouts_per_seed: int
    alpha: float
    draws: int
    seed_sd_logit: float
    power_cmh: float
    power_fisher_pooled: float
    power_seed_interval: float


def _finite(value: float) -> float | None:
    """``value`` as a float, or None where it is NaN or infinite (JSON has neither)."""
    value = float(value)
    return value if math.isfinite(value) else None


def seed_rates(counts: Sequence[Counts]) -> np.ndarray:
    """Each training seed's success rate."""
    return np.array([s / n for s, n in counts], dtype=float)


def t_interval(
    values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Student-t interval of the mean of ``values`` (>= 2): the seeds are the sample.
    Identical values give the degenerate interval at their mean (no spread observed)."""
    from scipy import stats

    sample = np.asarray(values, dtype=float)
    if len(sample) < 2:
        raise ValueError("a t interval needs at least 2 values")
    mean, sem = float(sample.mean()), float(stats.sem(sample))
    if sem == 0.0:
        return mean, mean
    low, high = stats.t.interval(confidence, df=len(sample) - 1, loc=mean, scale=sem)
    return float(low), float(high)


def wilson_interval(
    successes: int, rollouts: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval of one policy's success rate over its rollouts."""
    from statsmodels.stats.proportion import proportion_confint

    low, high = proportion_confint(successes, rollouts, alpha=1 - confidence, method="wilson")
    return float(low), float(high)


def summarise_cell(counts: Sequence[Counts], confidence: float = CONFIDENCE) -> Cell:
    """One Table I cell: per-seed rates, their mean and its interval (see module doc).

    The t interval is clipped to [0, 1] (it is symmetric and knows nothing of the bounds).
    """
    rates = seed_rates(counts)
    successes, rollouts = sum(s for s, _ in counts), sum(n for _, n in counts)
    if len(counts) >= 2 and float(np.ptp(rates)) > 0:
        low, high = t_interval(rates, confidence)
        low, high, kind = max(low, 0.0), min(high, 1.0), SEED_INTERVAL
    elif len(counts) >= 2:
        (low, high), kind = wilson_interval(successes, rollouts, confidence), NO_SPREAD_INTERVAL
    else:
        (low, high), kind = wilson_interval(successes, rollouts, confidence), ROLLOUT_INTERVAL
    return {
        "seeds": len(counts),
        "successes": successes,
        "rollouts": rollouts,
        "per_seed_rate": rates.tolist(),
        "per_seed_counts": [list(c) for c in counts],
        "mean_rate": float(rates.mean()),
        "std_rate": float(rates.std(ddof=1)) if len(rates) >= 2 else 0.0,
        "ci_low": low,
        "ci_high": high,
        "interval": kind,
        "confidence": confidence,
    }


def seed_difference(
    a: Sequence[Counts], b: Sequence[Counts], confidence: float = CONFIDENCE
) -> SeedDifference:
    """Per-seed difference in success rate, ``b`` minus ``a`` (seed k of one input set
    against seed k of the other), its mean and t interval over seeds (None with 1 seed)."""
    if len(a) != len(b):
        raise ValueError(f"both input sets need the same seeds, got {len(a)} and {len(b)}")
    differences = seed_rates(b) - seed_rates(a)
    low = high = None
    interval = "none (1 training seed)"
    if len(differences) >= 2 and float(np.ptp(differences)) > 0:
        lo, hi = t_interval(differences, confidence)
        low, high, interval = max(lo, -1.0), min(hi, 1.0), SEED_INTERVAL
    elif len(differences) >= 2:
        low, high = _newcombe(a, b, confidence)
        interval = NO_SPREAD_DIFFERENCE
    return {
        "per_seed": differences.tolist(),
        "mean": float(differences.mean()),
        "ci_low": low,
        "ci_high": high,
        "interval": interval,
    }


def _newcombe(a: Sequence[Counts], b: Sequence[Counts], confidence: float) -> tuple[float, float]:
    """Newcombe's hybrid score interval of (b - a) on the rollouts pooled over seeds."""
    from statsmodels.stats.proportion import confint_proportions_2indep

    (sa, na), (sb, nb) = ((sum(s for s, _ in c), sum(n for _, n in c)) for c in (a, b))
    low, high = confint_proportions_2indep(
        sb, nb, sa, na, method="newcomb", compare="diff", alpha=1 - confidence
    )
    return float(low), float(high)


def _strata(a: Sequence[Counts], b: Sequence[Counts]) -> np.ndarray:
    """2 x 2 x seeds: rows ``b``, ``a``; columns success, failure (odds ratio > 1: b better)."""
    return np.array(
        [[[sb, nb - sb], [sa, na - sa]] for (sa, na), (sb, nb) in zip(a, b, strict=True)],
        dtype=float,
    ).transpose(1, 2, 0)


def cmh_test(a: Sequence[Counts], b: Sequence[Counts], confidence: float = CONFIDENCE) -> CmhTest:
    """Cochran-Mantel-Haenszel test of "same odds of success" stratified by training seed,
    with the Mantel-Haenszel pooled odds ratio (b against a) and its interval.

    The p-value is None where the test has no information: every rollout of both input
    sets had the same outcome in every seed.
    """
    from statsmodels.stats.contingency_tables import StratifiedTable

    table = StratifiedTable(_strata(a, b))
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        test = table.test_null_odds(correction=False)
        odds = table.oddsratio_pooled
        low, high = table.oddsratio_pooled_confint(alpha=1 - confidence)
    return {
        "test": "Cochran-Mantel-Haenszel, stratified by training seed",
        "statistic": _finite(test.statistic),
        "p_value": _finite(test.pvalue),
        "odds_ratio": _finite(odds),
        "odds_ratio_ci_low": _finite(low),
        "odds_ratio_ci_high": _finite(high),
        "continuity_correction": False,
        "strata": len(a),
    }


def pooled_fisher(a: Sequence[Counts], b: Sequence[Counts]) -> PooledFisher:
    """Fisher's exact test (two-sided) on the rollouts pooled over seeds: kept to compare
    with the earlier tables; it treats rollouts of one policy as independent."""
    from scipy.stats import fisher_exact

    sa, na = sum(s for s, _ in a), sum(n for _, n in a)
    sb, nb = sum(s for s, _ in b), sum(n for _, n in b)
    odds, p_value = fisher_exact([[sb, nb - sb], [sa, na - sa]])  # as _strata: b against a
    return {
        "test": "Fisher's exact (two-sided)",
        "note": POOLED_FISHER_NOTE,
        "successes_a": sa,
        "rollouts_a": na,
        "successes_b": sb,
        "rollouts_b": nb,
        "odds_ratio": _finite(odds),
        "p_value": float(p_value),
    }


def table_statistics(
    seed_counts: Mapping[str, Mapping[str, Sequence[Counts]]],
    inputs: Sequence[str],
    confidence: float = CONFIDENCE,
) -> dict[str, TaskStatistics]:
    """Per task: every column's cell (:func:`summarise_cell`) and, where both are there,
    the comparison of the first two input sets ``inputs[1]`` against ``inputs[0]``."""
    statistics: dict[str, TaskStatistics] = {}
    for task, by_label in seed_counts.items():
        cells = {label: summarise_cell(counts, confidence) for label, counts in by_label.items()}
        comparison: Comparison | None = None
        if len(inputs) >= 2 and inputs[0] in by_label and inputs[1] in by_label:
            a, b = by_label[inputs[0]], by_label[inputs[1]]
            comparison = {
                "a": inputs[0],
                "b": inputs[1],
                "cmh": cmh_test(a, b, confidence),
                "difference": seed_difference(a, b, confidence),
                "fisher_pooled": pooled_fisher(a, b),
            }
        statistics[task] = {"cells": cells, "comparison": comparison}
    return statistics


def _simulated_successes(
    rate: float, seeds: int, rollouts: int, draws: int, seed_sd: float, rng: np.random.Generator
) -> np.ndarray:
    """draws x seeds successes; with ``seed_sd`` each seed's policy has its own rate,
    normal around ``rate`` on the logit scale (between-seed variation)."""
    from scipy.special import expit, logit

    rates = np.full((draws, seeds), rate)
    if seed_sd > 0:
        clipped = np.clip(rate, 1e-6, 1 - 1e-6)
        rates = expit(logit(clipped) + seed_sd * rng.standard_normal((draws, seeds)))
    return rng.binomial(rollouts, rates)


def power(
    rate_a: float,
    rate_b: float,
    seeds: int,
    rollouts: int,
    *,
    test: str = "cmh",
    alpha: float = ALPHA,
    draws: int = POWER_DRAWS,
    seed_sd: float = 0.0,
    rng_seed: int = 0,
) -> float:
    """Chance that ``test`` rejects "no difference" at ``alpha`` when the input sets'
    true success rates are ``rate_a`` and ``rate_b``, with ``seeds`` training seeds of
    ``rollouts`` rollouts per arm each: the share of ``draws`` simulated experiments
    (seeded) where it does. ``cmh`` is the table's stratified test; ``fisher`` the
    pooled one; ``seed_interval`` the seed-level answer (:data:`TESTS`). A test without
    information (p None, no interval) counts as not rejecting."""
    if test not in TESTS:
        raise ValueError(f"test must be one of {TESTS}, got {test!r}")
    if not (0 <= rate_a <= 1 and 0 <= rate_b <= 1) or seeds < 1 or rollouts < 1:
        raise ValueError("rates must be in [0, 1], seeds and rollouts >= 1")
    rng = np.random.default_rng(rng_seed)
    a = _simulated_successes(rate_a, seeds, rollouts, draws, seed_sd, rng)
    b = _simulated_successes(rate_b, seeds, rollouts, draws, seed_sd, rng)
    if test == "fisher":  # pooled: only the totals matter
        a, b = a.sum(axis=1, keepdims=True), b.sum(axis=1, keepdims=True)
        n = seeds * rollouts
    else:
        n = rollouts
    # Many draws repeat an outcome: test each distinct one once.
    outcomes, index = np.unique(np.concatenate([a, b], axis=1), axis=0, return_inverse=True)
    half = a.shape[1]
    rejects = np.empty(len(outcomes), dtype=bool)
    for i, row in enumerate(outcomes):
        counts_a = [(int(s), n) for s in row[:half]]
        counts_b = [(int(s), n) for s in row[half:]]
        if test == "seed_interval":
            diff = seed_difference(counts_a, counts_b, confidence=1 - alpha)
            low, high = diff["ci_low"], diff["ci_high"]
            rejects[i] = low is not None and high is not None and (low > 0 or high < 0)
            continue
        result = (
            cmh_test(counts_a, counts_b) if test == "cmh" else pooled_fisher(counts_a, counts_b)
        )
        rejects[i] = result["p_value"] is not None and result["p_value"] < alpha
    return float(rejects[np.ravel(index)].mean())


def design_power(
    rates: tuple[float, float],
    seeds: int,
    rollouts: int,
    *,
    seed_sd: float = 0.0,
    draws: int = POWER_DRAWS,
) -> DesignPower:
    """The report's power entry: the table's test (CMH) and the pooled Fisher test, for
    the experiment's design, against the stated pair of success rates."""
    by_test = {
        test: power(*rates, seeds, rollouts, test=test, draws=draws, seed_sd=seed_sd)
        for test in TESTS
    }
    return {
        "rates": list(rates),
        "seeds": seeds,
        "rollouts_per_seed": rollouts,
        "alpha": ALPHA,
        "draws": draws,
        "seed_sd_logit": seed_sd,
        "power_cmh": by_test["cmh"],
        "power_fisher_pooled": by_test["fisher"],
        "power_seed_interval": by_test["seed_interval"],
    }


def describe_power(entry: DesignPower) -> str:
    """One line for the experiment's log and the table's caption."""
    a, b = entry["rates"]
    return (
        f"power to detect {100 * a:.0f} % vs {100 * b:.0f} % with {entry['seeds']} training "
        f"seed(s) x {entry['rollouts_per_seed']} rollouts per arm (alpha {entry['alpha']}, "
        f"{entry['draws']} simulated experiments"
        + (f", between-seed sd {entry['seed_sd_logit']:g} logit" if entry["seed_sd_logit"] else "")
        + f"): {100 * entry['power_seed_interval']:.0f} % (the seed-level interval of the "
        f"difference excludes 0), {100 * entry['power_cmh']:.0f} % (CMH across seeds, "
        f"rollout-level), {100 * entry['power_fisher_pooled']:.0f} % (Fisher, "
        f"{POOLED_FISHER_NOTE})"
    )
