"""`gelloforce eval` reports progress within a rollout, not only after it (learning/evaluate.py)."""

from __future__ import annotations

import json
from pathlib import Path

from gelloforce.app.cli import main
from gelloforce.episode.synthetic import write_synthetic_dataset


def test_eval_writes_tick_progress_beside_its_results(tmp_path: Path, capsys) -> None:
    data = tmp_path / "data"
    write_synthetic_dataset(data, 3, num_steps=30, cameras=("wrist",), image_hw=(24, 32))
    run = tmp_path / "run"
    train = ["train", "--data", str(data), "--inputs", "position", "--preset", "small"]
    assert main([*train, "--steps", "2", "--out", str(run), "--no-progress-bar"]) == 0
    out = tmp_path / "job" / "eval.json"
    out.parent.mkdir()
    argv = ["eval", "--run", str(run), "--task", "nut_assembly", "--rollouts", "2"]
    # Trained on synthetic joints, this policy's first target is nowhere near the arm: in
    # the leader's place (the default) every rollout is refused at engage, and says so.
    assert main([*argv, "--max-seconds", "2", "--no-progress-bar"]) == 0
    assert "engage refused" in capsys.readouterr().out
    # On the simulated hand the rollouts run their whole time limit: ticks to count.
    argv += ["--rollout-mode", "operator_hand"]
    assert main([*argv, "--max-seconds", "2", "--out", str(out), "--no-progress-bar"]) == 0
    records = [
        json.loads(line) for line in (out.parent / "progress.jsonl").read_text().splitlines()
    ]
    within = [r for r in records if r["event"] == "rollout" and r["rollout"] == 0]
    assert [r["step"] for r in within][:2] == [50, 100]  # once a simulated second
    assert all(r["total_steps"] == 200 and r["eta_s"] >= 0 for r in records)
    ends = [r for r in records if r["event"] == "rollout_end"]
    assert [r["step"] for r in ends] == [100, 200] and ends[-1]["eta_s"] == 0
    steps = [r["step"] for r in records]
    assert steps == sorted(steps)

    # Into a training run's folder the run's own progress.jsonl is left alone.
    before = (run / "progress.jsonl").read_text()
    assert (
        main([*argv, "--max-seconds", "1", "--out", str(run / "eval.json"), "--no-progress-bar"])
        == 0
    )
    assert (run / "progress.jsonl").read_text() == before
