"""Reading progress.jsonl while the job appends to it (app/web/jobs/progress.py)."""

from __future__ import annotations

import json
from pathlib import Path

from gelloforce.app.web.jobs.progress import read_progress, summarize


def test_partial_and_garbage_lines_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "progress.jsonl"
    path.write_text(
        '{"event": "step", "step": 10, "loss": 2.5, "total_steps": 100, "eta_s": 90}\n'
        "not json\n"
        '{"event": "step", "step": 20, "loss": 1.5, "val_loss": 1.9, "eta_s": 80}\n'
        '{"event": "step", "step": 3'  # being written right now
    )
    points = read_progress(path)
    assert [p["step"] for p in points] == [10, 20]
    summary = summarize(points)
    assert summary == {
        "step": 20, "total_steps": 100, "loss": 1.5, "val_loss": 1.9, "eta_s": 80, "points": 2,
        "rollouts_done": None, "rollouts_total": None, "successes": None,
    }  # fmt: skip


def test_an_evaluations_rollouts_and_successes_are_summarised(tmp_path: Path) -> None:
    """Issue 30 item 18: an eval job's page shows rollouts and successes (from its
    ``rollout_end`` lines), not a loss it never has."""
    path = tmp_path / "progress.jsonl"
    lines = [
        {"event": "rollout", "step": 50, "total_steps": 300, "rollout": 0, "rollouts": 3},
        {"event": "rollout_end", "step": 100, "rollout": 0, "rollouts": 3, "successes": 1},
        {"event": "rollout_end", "step": 200, "rollout": 1, "rollouts": 3, "successes": 1},
    ]
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    summary = summarize(read_progress(path))
    assert (summary["rollouts_done"], summary["rollouts_total"], summary["successes"]) == (2, 3, 1)
    assert summary["loss"] is None


def test_missing_file_is_no_progress(tmp_path: Path) -> None:
    assert read_progress(tmp_path / "nope.jsonl") == []
    assert summarize([])["step"] is None
