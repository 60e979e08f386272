"""An experiment's record outlives its machine: saved, restored into a fresh folder, and
the same command resumes there without redoing what the record holds."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict

import pytest

from gelloforce.learning.experiment import ExperimentConfig, run_experiment
from gelloforce.learning.experiment_record import RecordError, restore_record, save_record
from tests.learning.test_experiment import TOY as EXPERIMENT_TOY

#: test_experiment.py's smallest complete experiment, trained and rolled out briefly.
TOY = {**EXPERIMENT_TOY, "steps": 20, "rollout_seconds": 1.0}
POSITION = "nut_assembly__position__seed0"
FORCE = "nut_assembly__position_force__seed0"


def _episodes(folder):
    return sorted((folder / "data" / "nut_assembly").glob("episode_*"))


def test_a_fresh_machine_resumes_from_the_saved_record(tmp_path):
    from gelloforce.app.cli import main

    config = ExperimentConfig(**TOY)
    first_machine = tmp_path / "scratch_a"
    first = run_experiment(config, first_machine, progress=False)
    kept = tmp_path / "results"
    assert main(["experiment-record", "--out", str(first_machine), "--to", str(kept)]) == 0
    # The record is small: evaluations, progress, seconds, report; no checkpoint, no episode.
    saved = {p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()}
    assert {f"eval/{POSITION}.json", f"eval/{FORCE}.json", "table1.md"} <= saved
    assert "runs/nut_assembly/position/seed0/progress.jsonl" in saved
    assert "data/nut_assembly/stage_times.jsonl" in saved
    assert not any(p.endswith((".pt", ".hdf5")) for p in saved)
    assert not _episodes(kept)

    # The machine is gone. A fresh folder, the record restored: nothing is redone, and
    # the cost of the first machine's sitting is still counted.
    second_machine = tmp_path / "scratch_b"
    restored = restore_record(kept, second_machine)
    assert "data/nut_assembly/recording_summary.json" not in restored
    again = run_experiment(config, second_machine, progress=False)
    assert again["stages_run"] == []
    assert again["seed_counts"] == first["seed_counts"]
    assert not _episodes(second_machine)  # the task was not recorded again
    assert not (
        second_machine / "runs" / "nut_assembly" / "position" / "seed0" / "checkpoint_last.pt"
    ).exists()
    assert any(k.startswith("train/") for k in again["timings_s"])
    assert "record/nut_assembly" in again["timings_s"]
    assert len(again["sittings"]) == 2
    board = json.loads((second_machine / "experiment_stages.json").read_text())
    states = {s["key"]: s["state"] for s in board["stages"]}
    assert states["record/nut_assembly"] == "reused"

    # A machine lost before one leg was evaluated: only that leg, and the demonstrations
    # it needs, are made again; the recording is then paid (and counted) twice.
    partial = tmp_path / "results_partial"
    shutil.copytree(kept, partial)
    (partial / "eval" / f"{FORCE}.json").unlink()
    third_machine = tmp_path / "scratch_c"
    restore_record(partial, third_machine)
    last = run_experiment(config, third_machine, progress=False)
    assert sorted(last["stages_run"]) == [
        "eval/nut_assembly/position_force/seed0",
        "record/nut_assembly",
        "train/nut_assembly/position_force/seed0",
    ]
    assert len(_episodes(third_machine)) == 2
    times = (third_machine / "data" / "nut_assembly" / "stage_times.jsonl").read_text()
    assert len(times.splitlines()) == 2
    assert save_record(third_machine, partial)  # the new leg joins the kept record
    assert (partial / "eval" / f"{FORCE}.json").exists()


def _config_file(folder, tasks=("nut_assembly",), **changes):
    folder.mkdir(parents=True, exist_ok=True)
    config = ExperimentConfig(tasks=tasks, seeds=1, episodes=2, **changes)
    (folder / "experiment_config.json").write_text(json.dumps(asdict(config)))


def test_records_of_other_experiments_are_refused_and_nothing_is_lost(tmp_path):
    kept, scratch = tmp_path / "kept", tmp_path / "scratch"
    _config_file(kept)
    _config_file(scratch, report_seed_start=4000)
    with pytest.raises(RecordError, match="different experiments"):
        restore_record(kept, scratch)
    with pytest.raises(RecordError, match="different experiments"):
        save_record(scratch, kept)
    with pytest.raises(RecordError, match="no experiment record"):
        restore_record(tmp_path / "empty", scratch)

    # Same experiment: a ledger is merged both ways (a line cut short by a kill is
    # dropped), a file the folder has is never overwritten by a restore, and a save
    # deletes nothing the kept record has.
    _config_file(scratch)
    old = '{"started_at": 1.0, "last_seen": 5.0, "wall_s": 4.0, "finished": false}\n'
    new = '{"started_at": 9.0, "last_seen": 12.0, "wall_s": 3.0, "finished": true}\n'
    (kept / "experiment_sittings.jsonl").write_text(old)
    (scratch / "experiment_sittings.jsonl").write_text(new + '{"started_at": 20')
    (kept / "eval").mkdir()
    (kept / "eval" / f"{POSITION}.json").write_text('{"success_rate": 1.0}')
    (scratch / "eval").mkdir()
    (scratch / "eval" / f"{POSITION}.json").write_text('{"success_rate": 0.5}')
    (kept / "eval" / f"{FORCE}.json").write_text('{"success_rate": 0.0}')
    written = restore_record(kept, scratch)
    assert f"eval/{FORCE}.json" in written and f"eval/{POSITION}.json" not in written
    assert json.loads((scratch / "eval" / f"{POSITION}.json").read_text())["success_rate"] == 0.5
    assert (scratch / "experiment_sittings.jsonl").read_text() == new + old
    (scratch / "eval" / f"{FORCE}.json").unlink()
    save_record(scratch, kept)
    assert (kept / "eval" / f"{FORCE}.json").exists()
    assert (kept / "experiment_sittings.jsonl").read_text() == old + new
    # A training's progress travels only with its evaluation (alone it would be resumed
    # from a checkpoint that did not travel).
    progress = scratch / "runs" / "nut_assembly" / "position_force" / "seed0" / "progress.jsonl"
    progress.parent.mkdir(parents=True)
    progress.write_text('{"event": "start"}\n')
    assert "runs/nut_assembly/position_force/seed0/progress.jsonl" not in save_record(scratch, kept)


def test_a_task_per_sitting_keeps_every_task_in_the_recorded_config(tmp_path):
    """Each sitting writes its own call's config; the record names all of them."""
    kept, scratch = tmp_path / "kept", tmp_path / "scratch"
    _config_file(kept, tasks=("drawer_opening",))
    _config_file(scratch, tasks=("nut_assembly",))
    assert save_record(scratch, kept) == ["experiment_config.json"]
    saved = json.loads((kept / "experiment_config.json").read_text())
    assert saved["tasks"] == ["drawer_opening", "nut_assembly"]
    assert save_record(scratch, kept) == []  # saving again changes nothing
