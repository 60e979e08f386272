"""Study results: Table II as JSON and CSV, the long-format export, the box plots."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from fastapi import APIRouter
from fastapi.responses import Response

from gelloforce.app.web.deps import CurrentUser, DbSession, Id

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from gelloforce.studies.analysis import AnalysisResult
    from gelloforce.studies.trials import ConditionOutcomes, TrialSummary

router = APIRouter(prefix="/api/studies", tags=["results"])

MIN_PAIRS_FOR_PLOT = 1


def _finite(value: float | None) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def result_dict(result: AnalysisResult) -> dict[str, object]:
    """The analysis as plain JSON (NaN, which JSON lacks, becomes null)."""
    rows = []
    for row in result.rows:
        t = row.test
        rows.append(
            {
                "key": row.key,
                "title": row.title,
                "mean_a": _finite(row.mean_a),
                "sd_a": _finite(row.sd_a),
                "mean_b": _finite(row.mean_b),
                "sd_b": _finite(row.sd_b),
                "statistic": _finite(t.statistic),
                "p_value": _finite(t.p_value),
                "p_bonferroni": _finite(row.p_bonferroni),
                "method": t.method,
                "n_pairs": t.n_pairs,
                "n_nonzero": t.n_nonzero,
                "effect_size": _finite(t.effect_size),
            }
        )
    return {
        "study": result.study_name,
        "task": result.task,
        "condition_a": result.condition_a.describe(),
        "condition_b": result.condition_b.describe(),
        "n_pairs": result.n_pairs,
        "n_sequence_ab": result.n_sequence_ab,
        "n_sequence_ba": result.n_sequence_ba,
        "n_excluded": result.n_excluded,
        "zero_method": result.zero_method,
        "effect_size_formula": result.effect_size_formula,
        "rows": rows,
        "trials": None if result.trials is None else _trials_dict(result.trials),
    }


def _trials_dict(trials: TrialSummary) -> dict[str, object]:
    def side(c: ConditionOutcomes) -> dict[str, object]:
        return {
            "n_trials": c.n_trials,
            "n_success": c.n_success,
            "success_rate": c.success_rate,
            "success_ci": None if c.success_ci is None else list(c.success_ci),
            "median_time_s": c.median_time_s,
            "time_iqr_s": None if c.time_iqr_s is None else list(c.time_iqr_s),
        }

    t = trials.time_test
    return {
        "a": side(trials.a),
        "b": side(trials.b),
        "n_pairs_success": trials.n_pairs_success,
        "only_a": trials.only_a,
        "only_b": trials.only_b,
        "mcnemar_p": trials.mcnemar_p,
        "time_p_value": _finite(t.p_value),
        "time_effect_size": _finite(t.effect_size),
        "time_n_pairs": t.n_pairs,
        "time_n_nonzero": t.n_nonzero,
    }


def analyze_study(db: Session, study_id: Id) -> AnalysisResult:
    from gelloforce.studies import analyze, get_study

    return analyze(db, get_study(db, study_id))


@router.get("/{study_id}/results")
def results(study_id: Id, user: CurrentUser, db: DbSession) -> dict[str, object]:
    return result_dict(analyze_study(db, study_id))


@router.get("/{study_id}/results.csv", response_class=Response)
def results_csv(study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    """Table II with every number at full precision."""
    return _csv(analyze_study(db, study_id).to_csv(), f"study-{study_id}-results.csv")


@router.get("/{study_id}/export.csv", response_class=Response)
def export_csv(study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    """Long format: one row per participant, condition and subscale (no demographics)."""
    from gelloforce.studies import export_long_csv, get_study

    study = get_study(db, study_id)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "export.csv"
        export_long_csv(db, study, path)
        text = path.read_text(encoding="utf-8")
    return _csv(text, f"study-{study_id}-tlx-long.csv")


@router.get("/{study_id}/trials.csv", response_class=Response)
def trials_csv(study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    """Per trial: participant, sequence, period, condition, success, task time, notes and
    the recordings (withdrawn participants left out)."""
    from gelloforce.studies import get_study
    from gelloforce.studies.trials import trial_rows
    from gelloforce.studies.trials import trials_csv as render

    return _csv(render(trial_rows(db, get_study(db, study_id))), f"study-{study_id}-trials.csv")


@router.get("/{study_id}/boxplot.png", response_class=Response)
def boxplot(study_id: Id, user: CurrentUser, db: DbSession) -> Response:
    from fastapi import HTTPException

    result = analyze_study(db, study_id)
    if result.n_pairs < MIN_PAIRS_FOR_PLOT:
        raise HTTPException(
            404, "no complete pairs yet: the plot needs both TLX answers of a participant"
        )
    with tempfile.TemporaryDirectory() as tmp:
        data = result.boxplot(Path(tmp) / "boxplot.png").read_bytes()
    return Response(data, media_type="image/png")


def _csv(text: str, filename: str) -> Response:
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
