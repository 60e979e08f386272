"""Study analysis: per-subscale mean +- sd per condition, Wilcoxon, Bonferroni, period effect.

Only complete pairs enter: participants who are not withdrawn and answered the TLX for
both conditions. Differences are always B - A (the condition keys), so a positive effect
size means higher workload with condition B.

The order check is the two-period crossover test for a period effect (learning or
fatigue across the session): the within-subject difference A - B of the participants in
sequence AB is compared with that of sequence BA by a two-sided Mann-Whitney U test. In
AB, A - B = treatment + (period 1 - period 2); in BA, A - B = treatment + (period 2 -
period 1): the treatment effect is the same in both groups and cancels, a period effect
moves the groups apart by twice its size. (A signed-rank test of period 2 - period 1
pooled over both sequences would carry the treatment effect, +tau in one sequence and
-tau in the other, as noise, and miss the period effect.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import Session

from gelloforce.studies.models import Participant, Study, TLXResponse
from gelloforce.studies.stats import (
    EFFECT_SIZE_FORMULA,
    MannWhitneyOutcome,
    WilcoxonOutcome,
    bonferroni,
    mann_whitney,
    mean_sd,
    paired_wilcoxon,
)
from gelloforce.studies.tlx import SUBSCALE_KEYS, SUBSCALES_BY_KEY

if TYPE_CHECKING:
    from gelloforce.studies.trials import TrialSummary

RAW_TLX = "raw_tlx"
WEIGHTED_TLX = "weighted_tlx"
_TITLES = {
    **{k: s.title for k, s in SUBSCALES_BY_KEY.items()},
    RAW_TLX: "Raw TLX",
    WEIGHTED_TLX: "Weighted TLX",
}


@dataclass(frozen=True)
class ConditionInfo:
    """A condition as the (unblinded) analysis reports it."""

    key: str
    blind_label: str
    feedback_law: str
    k_f: float
    compensation: bool = False
    """Leader compensation on (issue 17): two conditions may differ only in this."""

    def describe(self) -> str:
        comp = ", leader compensation" if self.compensation else ""
        return f"{self.blind_label} ({self.feedback_law}, k_f = {self.k_f:g}{comp})"


@dataclass(frozen=True)
class SubscaleResult:
    """One row of Table II: a subscale (or the overall score) in both conditions."""

    key: str
    title: str
    mean_a: float
    sd_a: float
    mean_b: float
    sd_b: float
    test: WilcoxonOutcome
    p_bonferroni: float | None
    """Adjusted over the six subscales; None for the overall scores (not in the family)."""


@dataclass(frozen=True)
class OrderResult:
    """Period (order) effect check of one subscale, see the module docstring."""

    key: str
    title: str
    mean_p1: float
    sd_p1: float
    mean_p2: float
    sd_p2: float
    """Ratings per period, pooled over both sequences (descriptive)."""
    mean_diff_ab: float
    sd_diff_ab: float
    mean_diff_ba: float
    sd_diff_ba: float
    """A - B within each participant, per sequence."""
    period_effect: float
    """Estimate of period 2 - period 1: (mean A - B in BA - mean A - B in AB) / 2."""
    test: MannWhitneyOutcome
    """A - B of sequence BA (first) vs sequence AB (second): U and the rank-biserial r
    are those of BA, so r > 0 means higher ratings in period 2."""


@dataclass(frozen=True)
class AnalysisResult:
    """Everything the study reports; render with the ``to_*`` methods or :meth:`boxplot`."""

    study_name: str
    task: str
    condition_a: ConditionInfo
    condition_b: ConditionInfo
    n_pairs: int
    n_sequence_ab: int
    n_sequence_ba: int
    n_excluded: int
    """Enrolled participants left out (withdrawn or missing a TLX)."""
    zero_method: str
    rows: tuple[SubscaleResult, ...]
    order_rows: tuple[OrderResult, ...]
    values: dict[str, tuple[list[float], list[float]]] = field(repr=False)
    """Per key: (values under A, values under B), in participant order (for plots)."""

    effect_size_formula: str = EFFECT_SIZE_FORMULA
    trials: TrialSummary | None = None
    """Success and task time per condition (:mod:`studies.trials`); None when analysed
    from the TLX pairs alone."""

    def to_markdown(self) -> str:
        from gelloforce.studies.report import render_markdown

        return render_markdown(self)

    def to_csv(self, path: str | Path | None = None) -> str:
        """The results table as CSV text; also written to ``path`` if given."""
        from gelloforce.studies.report import render_csv

        text = render_csv(self)
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text

    def boxplot(self, path: str | Path) -> Path:
        """A PNG with one box plot panel per subscale (A vs B)."""
        from gelloforce.studies.report import render_boxplot

        return render_boxplot(self, Path(path))


@dataclass(frozen=True)
class PairedAnswers:
    """The complete pairs of one study, as plain numbers (what the analysis consumes)."""

    codes: list[str]
    sequences: list[str]
    a: dict[str, list[float]]
    b: dict[str, list[float]]
    n_excluded: int


def collect_pairs(session: Session, study: Study) -> PairedAnswers:
    """Gather complete A/B pairs per participant (withdrawn participants excluded)."""
    cond = {c.key: c for c in study.conditions}
    by_id = {c.id: c.key for c in study.conditions}
    participants = list(
        session.scalars(
            select(Participant).where(Participant.study_id == study.id).order_by(Participant.id)
        )
    )
    codes, sequences = [], []
    keys = (*SUBSCALE_KEYS, RAW_TLX, WEIGHTED_TLX)
    a: dict[str, list[float]] = {k: [] for k in keys}
    b: dict[str, list[float]] = {k: [] for k in keys}
    complete: list[dict[str, TLXResponse]] = []
    excluded = 0
    for p in participants:
        answers = {by_id[r.condition_id]: r for r in p.tlx_responses}
        if p.withdrawn or set(answers) != set(cond):
            excluded += 1
            continue
        codes.append(p.code)
        sequences.append(p.sequence)
        complete.append(answers)
    weighted_ok = bool(complete) and all(r.pairwise for ans in complete for r in ans.values())
    for ans in complete:
        for side, store in (("A", a), ("B", b)):
            r = ans[side]
            for k in SUBSCALE_KEYS:
                store[k].append(float(getattr(r, k)))
            store[RAW_TLX].append(float(r.raw_score))
            if weighted_ok:
                weighted = r.weighted_score()
                if weighted is None:  # weighted_ok says every answer has its pairwise part
                    raise ValueError(f"participant {p.code}: weighted TLX missing")
                store[WEIGHTED_TLX].append(weighted)
    if not weighted_ok:
        del a[WEIGHTED_TLX], b[WEIGHTED_TLX]
    return PairedAnswers(codes, sequences, a, b, excluded)


def analyze(session: Session, study: Study, *, zero_method: str = "wilcox") -> AnalysisResult:
    """Analyse a study's TLX answers (see the module docstring for what enters)."""
    from dataclasses import replace

    from gelloforce.studies.trials import summarize_trials, trial_rows

    pairs = collect_pairs(session, study)
    result = analyze_pairs(pairs, study, zero_method=zero_method)
    return replace(result, trials=summarize_trials(trial_rows(session, study)))


def analyze_pairs(
    pairs: PairedAnswers, study: Study, *, zero_method: str = "wilcox"
) -> AnalysisResult:
    """The analysis proper, on already collected pairs."""
    cond = {
        c.key: ConditionInfo(c.key, c.blind_label, c.feedback_law, c.k_f, bool(c.compensation))
        for c in study.conditions
    }
    tests = {k: paired_wilcoxon(pairs.a[k], pairs.b[k], zero_method=zero_method) for k in pairs.a}
    adjusted = dict(
        zip(SUBSCALE_KEYS, bonferroni([tests[k].p_value for k in SUBSCALE_KEYS]), strict=True)
    )
    rows = tuple(
        SubscaleResult(
            k, _TITLES[k], *mean_sd(pairs.a[k]), *mean_sd(pairs.b[k]), tests[k], adjusted.get(k)
        )
        for k in pairs.a
    )
    order_rows = [_order_result(k, pairs.a[k], pairs.b[k], pairs.sequences) for k in pairs.a]
    return AnalysisResult(
        study_name=study.name,
        task=study.task,
        condition_a=cond["A"],
        condition_b=cond["B"],
        n_pairs=len(pairs.codes),
        n_sequence_ab=pairs.sequences.count("AB"),
        n_sequence_ba=pairs.sequences.count("BA"),
        n_excluded=pairs.n_excluded,
        zero_method=zero_method,
        rows=rows,
        order_rows=tuple(order_rows),
        values={k: (pairs.a[k], pairs.b[k]) for k in pairs.a},
    )


def _order_result(key: str, a: list[float], b: list[float], sequences: list[str]) -> OrderResult:
    """The period-effect check of one subscale (see the module docstring)."""
    rows = list(zip(a, b, sequences, strict=True))
    p1 = [x if seq == "AB" else y for x, y, seq in rows]
    p2 = [y if seq == "AB" else x for x, y, seq in rows]
    diff_ab = [x - y for x, y, seq in rows if seq == "AB"]
    diff_ba = [x - y for x, y, seq in rows if seq == "BA"]
    mean_ab, sd_ab = mean_sd(diff_ab)
    mean_ba, sd_ba = mean_sd(diff_ba)
    return OrderResult(
        key,
        _TITLES[key],
        *mean_sd(p1),
        *mean_sd(p2),
        mean_ab,
        sd_ab,
        mean_ba,
        sd_ba,
        (mean_ba - mean_ab) / 2,  # NaN when a sequence is empty
        mann_whitney(diff_ba, diff_ab, names=("BA", "AB")),
    )
