"""Rendering of an :class:`~studies.analysis.AnalysisResult`: Markdown, CSV, box plots."""

from __future__ import annotations

import csv
import io
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.studies.stats import MWU_MIN_PER_SAMPLE
from gelloforce.studies.tlx import SUBSCALE_KEYS

if TYPE_CHECKING:
    from gelloforce.studies.analysis import AnalysisResult
    from gelloforce.studies.trials import ConditionOutcomes, TrialSummary

CSV_COLUMNS: tuple[str, ...] = (
    "subscale",
    "n_pairs",
    "mean_a",
    "sd_a",
    "mean_b",
    "sd_b",
    "statistic_w",
    "p_value",
    "p_bonferroni",
    "method",
    "zero_method",
    "n_nonzero",
    "r_plus",
    "r_minus",
    "effect_size_rank_biserial",
)


def _num(value: float | None, digits: int = 1) -> str:
    if value is None or math.isnan(value):
        return "—"
    return f"{value:.{digits}f}"


def _p(value: float | None) -> str:
    if value is None or math.isnan(value):
        return "—"
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def render_markdown(result: AnalysisResult) -> str:
    """Table II (mean ± sd per condition, test columns) plus the methods and order check."""
    a, b = result.condition_a, result.condition_b
    lines = [
        f"# NASA-TLX results: {result.study_name}",
        "",
        f"Task: {result.task}. Complete pairs: {result.n_pairs} "
        f"(AB: {result.n_sequence_ab}, BA: {result.n_sequence_ba}); excluded: {result.n_excluded}.",
        "",
        f"- A = {a.describe()}",
        f"- B = {b.describe()}",
        "",
        f"| Subscale | A: {a.blind_label} | B: {b.blind_label} | W | p | p (Bonferroni) | r_rb | n non-zero |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in result.rows:
        lines.append(
            f"| {row.title} | {_num(row.mean_a)} ± {_num(row.sd_a)} | {_num(row.mean_b)} ± {_num(row.sd_b)} "
            f"| {_num(row.test.statistic)} | {_p(row.test.p_value)} | {_p(row.p_bonferroni)} "
            f"| {_num(row.test.effect_size, 2)} | {row.test.n_nonzero}/{row.test.n_pairs} |"
        )
    methods = sorted({row.test.method for row in result.rows})
    lines += [
        "",
        "## Methods",
        "",
        f"- Two-sided Wilcoxon signed-rank test (scipy.stats.wilcoxon) of d = B − A per subscale; "
        f"method: {', '.join(methods)}; {result.rows[0].test.zero_handling if result.rows else ''}.",
        f"- Bonferroni adjustment over the {len(SUBSCALE_KEYS)} subscales (p × {len(SUBSCALE_KEYS)}, "
        "capped at 1); the overall scores are reported unadjusted.",
        f"- Effect size: {result.effect_size_formula}.",
        "- Values are mean ± sample sd (ddof = 1) on 0–100; higher is more workload "
        "(performance runs from 0 = perfect to 100 = failure).",
        "",
        "## Order effect (period effect of the crossover)",
        "",
        "Two-sided Mann–Whitney U test (scipy.stats.mannwhitneyu) of the within-subject "
        "difference A − B, sequence BA against sequence AB. In AB, A − B = treatment + "
        "(period 1 − period 2); in BA, A − B = treatment + (period 2 − period 1): the "
        "treatment effect cancels between the sequences and a period effect (learning or "
        "fatigue) moves them apart by twice its size. Estimate of period 2 − period 1: "
        "(mean A − B in BA − mean A − B in AB) / 2. U and r_rb = 2U / (n_BA n_AB) − 1 are "
        "those of BA, so r_rb > 0 means higher ratings in period 2. Method: exact (no "
        "ties, a sequence of at most 8), permutation (ties: every split of the "
        "participants between the sequences enumerated), asymptotic (normal approximation "
        "with tie and continuity corrections, larger groups), or not computed (fewer than "
        f"{MWU_MIN_PER_SAMPLE} participants in a sequence, or every difference the same). "
        "Assumes no carry-over from period 1 to period 2.",
        "",
        "| Subscale | Period 1 | Period 2 | A − B in AB | A − B in BA | Period 2 − 1 | U | p | r_rb | method |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for order in result.order_rows:
        t = order.test
        lines.append(
            f"| {order.title} | {_num(order.mean_p1)} ± {_num(order.sd_p1)} | {_num(order.mean_p2)} ± {_num(order.sd_p2)} "
            f"| {_num(order.mean_diff_ab)} ± {_num(order.sd_diff_ab)} (n = {t.n_second}) "
            f"| {_num(order.mean_diff_ba)} ± {_num(order.sd_diff_ba)} (n = {t.n_first}) "
            f"| {_num(order.period_effect)} | {_num(t.statistic)} | {_p(t.p_value)} "
            f"| {_num(t.effect_size, 2)} | {t.method} |"
        )
    if result.trials is not None:
        lines += ["", *render_trials_markdown(result.trials, a.blind_label, b.blind_label)]
    return "\n".join(lines) + "\n"


def _rate(c: ConditionOutcomes) -> str:
    if not c.n_trials or c.success_ci is None:
        return "—"
    low, high = c.success_ci
    return f"{c.n_success}/{c.n_trials} ({100 * c.n_success / c.n_trials:.0f} %, 95 % CI {100 * low:.0f}–{100 * high:.0f} %)"


def _time(c: ConditionOutcomes) -> str:
    if c.median_time_s is None or c.time_iqr_s is None:
        return "—"
    return f"{c.median_time_s:.1f} s (IQR {c.time_iqr_s[0]:.1f}–{c.time_iqr_s[1]:.1f})"


def render_trials_markdown(trials: TrialSummary, label_a: str, label_b: str) -> list[str]:
    """The trial outcomes section: success and task time per condition, paired tests."""
    t = trials.time_test
    return [
        "## Trial outcomes",
        "",
        f"| | A: {label_a} | B: {label_b} | paired test |",
        "|---|---|---|---|",
        f"| Success | {_rate(trials.a)} | {_rate(trials.b)} | exact McNemar p = "
        f"{_p(trials.mcnemar_p)} ({trials.only_a} succeeded with A only, {trials.only_b} with "
        f"B only, of {trials.n_pairs_success} pairs) |",
        f"| Task time, median | {_time(trials.a)} | {_time(trials.b)} | Wilcoxon B − A "
        f"p = {_p(t.p_value)}, r_rb = {_num(t.effect_size, 2)} ({t.n_nonzero}/{t.n_pairs} "
        "non-zero) |",
        "",
        "Per-trial outcomes, notes and recordings: the trials CSV (`study export --trials`, "
        "or Results → Download trials).",
    ]


def render_csv(result: AnalysisResult) -> str:
    """One row per subscale with every reported number at full precision."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in result.rows:
        t = row.test
        writer.writerow(
            [
                row.key,
                t.n_pairs,
                row.mean_a,
                row.sd_a,
                row.mean_b,
                row.sd_b,
                t.statistic,
                t.p_value,
                "" if row.p_bonferroni is None else row.p_bonferroni,
                t.method,
                t.zero_method,
                t.n_nonzero,
                t.r_plus,
                t.r_minus,
                t.effect_size,
            ]
        )
    return buf.getvalue()


def _plain(text: str) -> str:
    """``text`` as matplotlib shows it literally: a ``$`` would start mathtext, and a label
    such as ``$\\badmacro$`` then fails the whole plot (``Unknown symbol``)."""
    return text.replace("$", r"\$")


def render_boxplot(result: AnalysisResult, path: Path) -> Path:
    """One panel per subscale (and the raw score), a box per condition, points overlaid."""
    import matplotlib

    matplotlib.use("Agg")  # headless: the CLI and the web job runner have no display
    import matplotlib.pyplot as plt

    keys = [row.key for row in result.rows]
    ncols = 4
    nrows = math.ceil(len(keys) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 3.2 * nrows), squeeze=False)
    labels = [_plain(result.condition_a.blind_label), _plain(result.condition_b.blind_label)]
    for ax, row in zip(axes.flat, result.rows, strict=False):
        a_vals, b_vals = result.values[row.key]
        ax.boxplot([a_vals, b_vals], tick_labels=labels, widths=0.5)
        for i, vals in enumerate((a_vals, b_vals), start=1):
            ax.plot([i] * len(vals), vals, "o", alpha=0.4, markersize=4)
        if row.p_bonferroni is not None:
            p_text = f"p = {_p(row.p_bonferroni)} (Bonferroni)"
        else:
            p_text = f"p = {_p(row.test.p_value)}"
        ax.set_title(f"{row.title}\n{p_text}")
        ax.set_ylim(-5, 105)
    for ax in list(axes.flat)[len(keys) :]:
        ax.set_visible(False)
    fig.suptitle(f"NASA-TLX: {_plain(result.study_name)} (n = {result.n_pairs})")
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        # A label in a script the font lacks is drawn as boxes: not worth a warning per
        # glyph in the server log.
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
