"""Trial outcomes: success, task time and notes per participant and condition.

The TLX answers say how a controller felt; the outcomes say what the participant got
done with it. Both belong in the results. Outcomes are read from the guided sessions
(``study_sessions``). Withdrawn participants are left out, as in the TLX analysis.

Per condition the summary gives successes out of recorded outcomes with a Wilson 95 %
interval and the median task time with its interquartile range. The paired comparison
uses the participants with an outcome under both conditions. For success it is the
exact McNemar test: a two-sided binomial test on the discordant pairs. For the task
time it is the same Wilcoxon signed-rank test as the TLX, of B - A.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from gelloforce.studies.models import Participant, Study
from gelloforce.studies.stats import WilcoxonOutcome, paired_wilcoxon

TRIAL_COLUMNS: tuple[str, ...] = (
    "participant",
    "sequence",
    "period",
    "condition",
    "blind_label",
    "success",
    "task_time_s",
    "notes",
    "recordings",
)


@dataclass(frozen=True)
class TrialRow:
    """One participant's trial under one condition (outcome fields None until recorded)."""

    participant: str
    sequence: str
    period: int
    condition: str
    blind_label: str
    success: bool | None
    task_time_s: float | None
    notes: str
    recordings: tuple[str, ...]


@dataclass(frozen=True)
class ConditionOutcomes:
    """What the trials under one condition achieved."""

    key: str
    n_trials: int
    """Trials with a recorded success or failure."""
    n_success: int
    success_ci: tuple[float, float] | None
    """Wilson 95 % interval of the success rate (None without trials)."""
    median_time_s: float | None
    time_iqr_s: tuple[float, float] | None

    @property
    def success_rate(self) -> float | None:
        return self.n_success / self.n_trials if self.n_trials else None


@dataclass(frozen=True)
class TrialSummary:
    """Both conditions' outcomes and their paired comparison."""

    a: ConditionOutcomes
    b: ConditionOutcomes
    n_pairs_success: int
    """Participants with a success/failure under both conditions."""
    only_a: int
    """Pairs that succeeded with A only (discordant); ``only_b`` likewise."""
    only_b: int
    mcnemar_p: float | None
    """Exact McNemar p (two-sided); None without discordant pairs."""
    time_test: WilcoxonOutcome
    """Task time B - A over the participants with a time under both."""


def trial_rows(session: Session, study: Study) -> list[TrialRow]:
    """Every non-withdrawn participant's sessions, in participant then period order."""
    conditions = {c.id: c for c in study.conditions}
    rows: list[TrialRow] = []
    participants = session.scalars(
        select(Participant)
        .where(Participant.study_id == study.id, Participant.withdrawn.is_(False))
        .order_by(Participant.id)
    )
    for p in participants:
        for s in sorted(p.sessions, key=lambda s: s.period):
            condition = conditions[s.condition_id]
            rows.append(
                TrialRow(
                    participant=p.code,
                    sequence=p.sequence,
                    period=s.period,
                    condition=condition.key,
                    blind_label=condition.blind_label,
                    success=s.success,
                    task_time_s=s.task_time_s,
                    notes=s.notes or "",
                    recordings=tuple(r.path for r in s.recordings),
                )
            )
    return rows


def _outcomes(key: str, rows: list[TrialRow]) -> ConditionOutcomes:
    from statsmodels.stats.proportion import proportion_confint

    judged = [r for r in rows if r.condition == key and r.success is not None]
    successes = sum(bool(r.success) for r in judged)
    ci = None
    if judged:
        low, high = proportion_confint(successes, len(judged), alpha=0.05, method="wilson")
        ci = (float(low), float(high))
    times = np.array(
        [r.task_time_s for r in rows if r.condition == key and r.task_time_s is not None]
    )
    median = float(np.median(times)) if times.size else None
    iqr = (float(np.percentile(times, 25)), float(np.percentile(times, 75))) if times.size else None
    return ConditionOutcomes(key, len(judged), successes, ci, median, iqr)


def summarize_trials(rows: list[TrialRow]) -> TrialSummary:
    """Per-condition outcomes and the paired tests (module docstring)."""
    from scipy.stats import binomtest

    by_participant: dict[str, dict[str, TrialRow]] = {}
    for r in rows:
        by_participant.setdefault(r.participant, {})[r.condition] = r
    both = [d for d in by_participant.values() if set(d) >= {"A", "B"}]
    judged = [d for d in both if d["A"].success is not None and d["B"].success is not None]
    only_a = sum(bool(d["A"].success) and not d["B"].success for d in judged)
    only_b = sum(bool(d["B"].success) and not d["A"].success for d in judged)
    discordant = only_a + only_b
    mcnemar = float(binomtest(only_b, discordant, 0.5).pvalue) if discordant else None
    timed = [d for d in both if d["A"].task_time_s is not None and d["B"].task_time_s is not None]
    time_test = paired_wilcoxon(
        [float(d["A"].task_time_s) for d in timed],  # type: ignore[arg-type]
        [float(d["B"].task_time_s) for d in timed],  # type: ignore[arg-type]
    )
    return TrialSummary(
        a=_outcomes("A", rows),
        b=_outcomes("B", rows),
        n_pairs_success=len(judged),
        only_a=only_a,
        only_b=only_b,
        mcnemar_p=mcnemar,
        time_test=time_test,
    )


def trials_csv(rows: list[TrialRow]) -> str:
    """The rows as CSV text (:data:`TRIAL_COLUMNS`); cells a spreadsheet would run as a
    formula (``=``, ``+``, ``-``, ``@`` first) are quoted with a leading apostrophe."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRIAL_COLUMNS)
    for r in rows:
        writer.writerow(
            [
                r.participant,
                r.sequence,
                r.period,
                r.condition,
                _cell(r.blind_label),
                "" if r.success is None else int(r.success),
                "" if r.task_time_s is None else f"{r.task_time_s:.3f}",
                _cell(r.notes),
                ";".join(r.recordings),
            ]
        )
    return out.getvalue()


def _cell(text: str) -> str:
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def export_trials_csv(session: Session, study: Study, path: str | Path) -> int:
    """Write :func:`trials_csv` of the study to ``path``; returns the number of rows."""
    rows = trial_rows(session, study)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(trials_csv(rows), encoding="utf-8")
    return len(rows)
