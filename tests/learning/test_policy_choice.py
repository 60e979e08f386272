"""Which policy of a run is meant (learning/policy_choice.py): the selection rule and
the policy an experiment reported for a leg, read back from its folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gelloforce.learning.checkpoint import policy_path
from gelloforce.learning.policy_choice import (
    DEFAULT_POLICY,
    is_policy_name,
    most_successful,
    reported_policy,
)


def _leg(tmp_path: Path, steps: list[int], **config: object) -> Path:
    """An experiment folder's layout with one leg whose snapshots are ``steps``."""
    (tmp_path / "experiment_config.json").write_text(json.dumps(config))
    run = tmp_path / "runs" / "door_opening" / "position_force" / "seed1"
    (run / "snapshots").mkdir(parents=True)
    for step in steps:
        (run / "snapshots" / f"policy_step{step}.pt").write_bytes(b"")
    return run


def _selection(tmp_path: Path, successes: dict[str, int]) -> None:
    folder = tmp_path / "selection"
    folder.mkdir(exist_ok=True)
    (folder / "door_opening__position_force__seed1.json").write_text(json.dumps(successes))


def test_most_successes_wins_and_a_tie_goes_to_the_later_snapshot() -> None:
    candidates = ["step1500", "step3000", "step4500"]
    assert most_successful({"step1500": 9, "step3000": 4, "step4500": 8}, candidates) == "step1500"
    assert most_successful({"step1500": 8, "step3000": 4, "step4500": 8}, candidates) == "step4500"


def test_the_leg_reports_what_its_selection_chose(tmp_path: Path) -> None:
    run = _leg(tmp_path, [3000, 1500, 6000, 4500], select_rollouts=10)
    _selection(tmp_path, {"step1500": 8, "step3000": 5, "step4500": 9, "step6000": 9})
    assert reported_policy(run) == "step6000"  # tie of 9: the later one
    assert policy_path(run, "selected") == run / "snapshots" / "policy_step6000.pt"


def test_an_unfinished_selection_names_what_is_missing(tmp_path: Path) -> None:
    run = _leg(tmp_path, [1500, 3000], select_rollouts=10)
    with pytest.raises(ValueError, match=r"has 0 of 2 candidates; missing step1500, step3000"):
        reported_policy(run)
    _selection(tmp_path, {"step1500": 3})
    with pytest.raises(ValueError, match=r"1 of 2 candidates; missing step3000"):
        reported_policy(run)


def test_without_selection_rollouts_the_experiments_policy_is_reported(tmp_path: Path) -> None:
    run = _leg(tmp_path, [], select_rollouts=0, policy="best")
    assert reported_policy(run) == "best"
    (tmp_path / "experiment_config.json").write_text(json.dumps({"select_rollouts": 0}))
    assert reported_policy(run) == DEFAULT_POLICY == "last"


def test_a_run_outside_an_experiment_is_refused_with_the_names_to_use(tmp_path: Path) -> None:
    run = tmp_path / "runs" / "nut" / "position" / "seed0"
    run.mkdir(parents=True)
    with pytest.raises(ValueError, match=r"not a leg of an experiment.*best, last or step<N>"):
        reported_policy(run)
    with pytest.raises(ValueError, match="not a leg of an experiment"):
        reported_policy(tmp_path / "run")  # too shallow to be one


def test_policy_names() -> None:
    assert all(map(is_policy_name, ["best", "last", "selected", "step0", "step6000"]))
    assert not any(map(is_policy_name, ["step", "stepx", "step-1", "Best", ""]))
