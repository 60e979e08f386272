"""Stages of an experiment: their order, and "finished" as the presence of commit files."""

from __future__ import annotations

import json

import pytest

from gelloforce.learning.stages import Leg, Stage, is_done, plan
from gelloforce.learning.storage import Storage


def test_plan_orders_stages_and_is_done_reads_commit_files(tmp_path) -> None:
    from gelloforce.learning.experiment import ExperimentConfig

    config = ExperimentConfig(tasks=("nut_assembly",), seeds=2, episodes=2)
    stages = plan(config)
    keys = [s.key for s in stages]
    assert keys[0] == "record/nut_assembly" and len(stages) == 1 + 2 * 2 * 2
    for stage in stages[1:]:
        assert keys.index(stage.depends_on().key) < keys.index(stage.key)
    storage = Storage(tmp_path)
    record, train = stages[0], stages[1]
    assert not is_done(record, storage, config) and not is_done(train, storage, config)
    summary = {"settings": {"task": "nut_assembly"}, "seeds": [0, 1]}
    storage.write_text("data/nut_assembly/recording_summary.json", json.dumps(summary))
    assert is_done(record, storage, config)
    assert not is_done(record, storage, ExperimentConfig(tasks=("nut_assembly",), episodes=3))
    run = f"runs/{train.leg.tag}/progress.jsonl"
    storage.write_text(run, '{"event": "start"}\n{"event": "step", "step": 5}\n')
    assert not is_done(train, storage, config)  # interrupted: resumed, not skipped
    storage.write_text(run, '{"event": "start"}\n{"event": "done"}\n')
    assert is_done(train, storage, config)
    with pytest.raises(ValueError, match="stage kind"):
        Stage("deploy", "nut_assembly")
    with pytest.raises(ValueError, match="no leg"):
        Stage("record", "nut_assembly", Leg("nut_assembly", "position", "position", 0))


def test_evaluated_legs_need_neither_training_nor_demonstrations(tmp_path) -> None:
    """A folder restored from an experiment's record (another machine) has evaluations
    but no checkpoints or episodes: what only fed those evaluations counts as done."""
    from gelloforce.learning.experiment import ExperimentConfig

    config = ExperimentConfig(tasks=("nut_assembly", "door_opening"), seeds=1, episodes=2)
    stages = {s.key: s for s in plan(config)}
    storage = Storage(tmp_path)
    nut_legs = [s.leg for s in stages.values() if s.kind == "eval" and s.task == "nut_assembly"]
    storage.write_text(f"eval/{nut_legs[0].file_name}.json", "{}")
    first = nut_legs[0].tag
    assert is_done(stages[f"train/{first}"], storage, config)
    assert is_done(stages[f"eval/{first}"], storage, config)
    # One nut leg still to train: its demonstrations are still needed.
    assert not is_done(stages["record/nut_assembly"], storage, config)
    assert not is_done(stages[f"train/{nut_legs[1].tag}"], storage, config)
    storage.write_text(f"eval/{nut_legs[1].file_name}.json", "{}")
    assert is_done(stages["record/nut_assembly"], storage, config)
    assert not is_done(stages["record/door_opening"], storage, config)
