"""Smoke test of `gelloforce train` (app/commands/learn.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.app.cli import main


def test_train_verb_trains_refuses_and_resumes(
    synthetic_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    common = [
        "train",
        "--data",
        str(synthetic_dataset),
        "--inputs",
        "position",
        "--seed",
        "0",
        "--preset",
        "small",
        "--out",
        str(run),
        "--no-progress-bar",
        "--val-every",
        "2",
        "--device",
        "cpu",
    ]
    assert main([*common, "--steps", "2"]) == 0
    assert "policy:" in capsys.readouterr().out
    assert (run / "policy_best.pt").is_file()
    assert main([*common, "--steps", "2"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*common, "--steps", "3", "--resume"]) == 0
    assert main([*common, "--steps", "3", "--cameras", "nope"]) == 2
    missing = ["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "x")]
    assert main(missing) == 2
    assert "does not exist" in capsys.readouterr().err


def test_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "gelloforce train --data" in capsys.readouterr().out
