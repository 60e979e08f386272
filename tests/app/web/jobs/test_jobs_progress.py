"""Reading progress.jsonl while the job appends to it (app/web/jobs/progress.py)."""

from __future__ import annotations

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
        "step": 20, "total_steps": 100, "loss": 1.5, "val_loss": 1.9, "eta_s": 80, "points": 2
    }  # fmt: skip


def test_missing_file_is_no_progress(tmp_path: Path) -> None:
    assert read_progress(tmp_path / "nope.jsonl") == []
    assert summarize([])["step"] is None
