"""The Table I runner end to end at toy size, and its resume-without-redoing behaviour."""

from __future__ import annotations

import json
from dataclasses import asdict

from gelloforce.learning.experiment import ExperimentConfig, run_experiment

#: The smallest complete experiment: one task, both input sets, one seed, one rollout.
TOY = dict(
    tasks=("nut_assembly",),
    inputs=("position", "position+force"),
    seeds=1,
    rollouts=1,
    episodes=2,
    preset="small",
    cameras={"wrist": (24, 32)},
)


def test_experiment_runs_end_to_end_and_resumes(tmp_path):
    config = ExperimentConfig(**TOY, steps=20, rollout_seconds=1.0)
    # An earlier sitting ran another task into this folder, with the same seed ranges.
    earlier = ExperimentConfig(**{**TOY, "tasks": ("door_opening",)}, steps=20)
    (tmp_path / "experiment_config.json").write_text(json.dumps(asdict(earlier)))
    first = run_experiment(config, tmp_path, progress=False)
    assert set(first["results"]["nut_assembly"]) == {"position", "position+force"}
    assert any(k.startswith("train/") for k in first["timings_s"])
    for name in (
        "table1.md",
        "table1.csv",
        "table1.png",
        "experiment_results.json",
        "failure_modes.md",
    ):
        assert (tmp_path / name).exists()
    # How each input set's rollouts failed, beside the table: one row per input set.
    modes = (tmp_path / "failure_modes.md").read_text()
    assert "## nut_assembly" in modes and "| position " in modes and "| position+force " in modes
    table = (tmp_path / "table1.md").read_text()
    assert "| nut_assembly |" in table and "position+force" in table
    # One training seed: the interval is the rollouts' Wilson interval, and says so.
    assert "Wilson interval over the rollouts (rollout-level" in table
    assert "report seed 2000 (held out" in table and "CMH" in table
    # The seed protocol and the stated power are in the report, as the config saved them.
    assert first["seed_protocol"]["report"] == {"start": 2000, "stop": 2001, "count": 1}
    assert first["seed_protocol"]["report_overlaps_development"] is False
    assert 0.0 <= first["power"]["power_cmh"] <= 1.0
    saved = json.loads((tmp_path / "experiment_config.json").read_text())
    assert (saved["demo_seed_start"], saved["report_seed_start"]) == (0, 2000)
    assert saved["tasks"] == ["door_opening", "nut_assembly"]  # the folder's, not the call's
    assert set(first["results"]) == {"nut_assembly"}  # the report is this call's
    evaluation = json.loads((tmp_path / "eval" / "nut_assembly__position__seed0.json").read_text())
    assert evaluation["rollouts"][0]["seed"] == 2000
    # The local backend keeps the same stage board as Ray's (the web job page's table).
    board = json.loads((tmp_path / "experiment_stages.json").read_text())
    assert board["backend"] == "local" and first["backend"] == "local"
    assert len(board["stages"]) == 1 + 2 * 2
    assert {s["state"] for s in board["stages"]} == {"done"}
    assert all(s["node"] and s["attempt"] == 1 for s in board["stages"])

    # An interrupted experiment: one evaluation is missing. Re-running redoes only that.
    evals = sorted((tmp_path / "eval").glob("*.json"))
    assert len(evals) == 2
    evals[0].unlink()
    second = run_experiment(config, tmp_path, progress=False)
    stages = set(second["stages_run"])
    assert len(second["legs_wall_s"]) == 2
    assert not any(k.startswith("train/") for k in stages)
    assert len([k for k in stages if k.startswith("eval/")]) == 1
    assert (
        json.loads((tmp_path / "data" / "nut_assembly" / "recording_summary.json").read_text())[
            "new_episodes"
        ]
        == []
    )

    # The eval verb on one of the trained runs, with a video of the rollout.
    from gelloforce.app.cli import main

    run_dir = tmp_path / "runs" / "nut_assembly" / "position_force" / "seed0"
    gif = tmp_path / "rollout.gif"
    out = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                "--run",
                str(run_dir),
                "--task",
                "nut_assembly",
                "--rollouts",
                "1",
                "--max-seconds",
                "0.5",
                "--video",
                str(gif),
                "--out",
                str(out),
                "--no-progress-bar",
            ]
        )
        == 0
    )
    assert gif.stat().st_size > 1000
    assert json.loads(out.read_text())["rollouts"][0]["seed"] == 1000


def test_diagnostic_leg_selection_by_rollouts_and_seed_level_tests(tmp_path):
    """The recipe's experiment options at toy size: DART demonstrations, the diagnostic
    learner as a third column, each run's policy chosen among snapshots by rollouts on
    the selection seeds, the CMH test by training seed and the pooled Fisher test (so
    labelled) per task in the report and the table."""
    from gelloforce.learning.checkpoint import snapshot_steps

    config = ExperimentConfig(
        tasks=("door_opening",),
        inputs=("position", "position+force"),
        seeds=1,
        rollouts=1,
        episodes=2,
        preset="small",
        steps=8,
        cameras={"wrist": (24, 32)},
        rollout_seconds=0.5,
        dart_fraction=0.5,
        diagnostic=True,
        select_rollouts=1,
        snapshots=2,
        execution="receding_horizon",
    )
    report = run_experiment(config, tmp_path, progress=False)
    assert set(report["results"]["door_opening"]) == {"position", "position+force", "diagnostic"}
    diag_run = tmp_path / "runs" / "door_opening" / "diagnostic" / "seed0"
    assert snapshot_steps(diag_run) == [4, 8]
    saved = json.loads((diag_run / "config.json").read_text())["model"]
    assert saved["camera_names"] == [] and saved["env_state_dim"] == 7
    choice = json.loads(
        (tmp_path / "selection" / "door_opening__diagnostic__seed0.json").read_text()
    )
    assert set(choice) == {"step4", "step8"}
    evaluation = json.loads(
        (tmp_path / "eval" / "door_opening__diagnostic__seed0.json").read_text()
    )
    assert evaluation["policy"] in {"step4", "step8"}
    # What `eval --policy selected` loads: the experiment's own choice, by its own rule.
    from gelloforce.learning.policy_choice import reported_policy

    assert reported_policy(diag_run) == evaluation["policy"]
    assert evaluation["rollouts"][0]["seed"] == 2000
    assert report["seed_protocol"]["selection"] == {"start": 500, "stop": 501, "count": 1}
    comparison = report["statistics"]["door_opening"]["comparison"]
    fisher = comparison["fisher_pooled"]
    assert fisher["rollouts_a"] == fisher["rollouts_b"] == 1 and 0.0 <= fisher["p_value"] <= 1.0
    assert fisher["note"] == "pooled over seeds (treats rollouts as independent)"
    assert comparison["cmh"]["strata"] == 1
    table = (tmp_path / "table1.md").read_text()
    assert "pooled Fisher p" in table and "(treats rollouts as independent)" in table
    assert table.splitlines()[0].endswith("| diagnostic |")


def test_parallel_legs_train_the_same_policies_as_sequential_ones(tmp_path):
    """Two legs in two spawned worker processes: the same runs (loss curves bit for bit,
    one thread each as here) and a complete table, as when they run one after another."""
    from gelloforce.learning.progress import read_progress

    base = dict(TOY, steps=12, rollout_seconds=0.5)
    sequential = run_experiment(ExperimentConfig(**base), tmp_path / "seq", progress=False)
    parallel = run_experiment(
        ExperimentConfig(**base, parallel_runs=2), tmp_path / "par", progress=False
    )
    assert set(parallel["results"]["nut_assembly"]) == set(sequential["results"]["nut_assembly"])
    for leg in ("position", "position_force"):
        curves = [
            [
                r["loss"]
                for r in read_progress(out / "runs" / "nut_assembly" / leg / "seed0")
                if r["event"] == "step"
            ]
            for out in (tmp_path / "seq", tmp_path / "par")
        ]
        assert curves[0] and curves[0] == curves[1], leg
    assert len([k for k in parallel["timings_s"] if k.startswith("eval/")]) == 2
    assert (tmp_path / "par" / "table1.md").exists()
