"""Rolling out one of a run's policies with an experiment's settings, and choosing one.

Shared by the evaluation stage of every backend (:mod:`gelloforce.learning.stages`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gelloforce.learning.evaluate import EvaluationResult
    from gelloforce.learning.experiment import ExperimentConfig


def roll_out(
    run_dir: Path,
    task: str,
    config: ExperimentConfig,
    rollouts: int,
    seed_offset: int,
    which: str,
    progress: bool,
    progress_dir: Path | None = None,
) -> EvaluationResult:
    """Rollouts of one of a run's policies with the experiment's rollout mode, controller,
    time limit and execution settings (:func:`learning.evaluate.evaluate`)."""
    from gelloforce.learning.evaluate import evaluate

    return evaluate(
        run_dir,
        task,
        rollouts,
        controller=config.controller,
        k_f=config.k_f,
        seed_offset=seed_offset,
        progress=progress,
        max_duration_s=config.rollout_seconds,
        execution=config.execution,
        ensemble_decay=config.ensemble_decay,
        query_period=config.query_period,
        which=which,
        progress_dir=progress_dir,
        rollout_mode=config.rollout_mode,
        batch=config.rollout_batch if config.rollout_mode == "leader" else 1,
    )


def select_policy(
    run_dir: Path, task: str, config: ExperimentConfig, record: Path, progress: bool
) -> str:
    """The run's policy with most successes over ``config.select_rollouts`` rollouts on
    the selection seeds (``config.selection_seed_start``..., disjoint from the
    demonstrations' and the report's), ties: the later one, as a ``which`` for
    :func:`learning.evaluate.evaluate`. Each candidate's outcome is stored in ``record``
    as it finishes (resumable)."""
    from gelloforce.learning.policy_choice import most_successful, snapshot_candidates

    done = json.loads(record.read_text()) if record.exists() else {}
    candidates = snapshot_candidates(run_dir)
    for which in candidates:
        if which in done:
            continue
        result = roll_out(
            run_dir,
            task,
            config,
            config.select_rollouts,
            config.selection_seed_start,
            which,
            progress,
        )
        done[which] = sum(bool(r["success"]) for r in result.rollouts)
        record.parent.mkdir(parents=True, exist_ok=True)
        tmp = record.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=2))
        tmp.replace(record)
    best = most_successful(done, candidates)
    print(f"{run_dir}: selection successes {done} -> {best}")
    return best
