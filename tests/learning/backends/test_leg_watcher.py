"""Legs in a process pool, followed through their progress files (learning/backends/local.py).

The pool says nothing about which leg started, so the stage table used to call every
submitted leg "running". Here each stage is pending until its training or evaluation
writes a record (with ``ProgressLog``, as they do), then running with its steps, and a
training that wrote ``done`` is done.
"""

from __future__ import annotations

import json
from pathlib import Path

from gelloforce.learning.backends.board import StageBoard
from gelloforce.learning.backends.local import _LegWatcher, _StatusWriter
from gelloforce.learning.experiment import ExperimentConfig
from gelloforce.learning.progress import ProgressLog
from gelloforce.learning.stages import leg_progress_files, legs, plan
from gelloforce.learning.storage import Storage
from tests.waiting import wait_for


def test_a_leg_is_running_only_once_its_progress_moves(tmp_path: Path) -> None:
    config = ExperimentConfig(tasks=("nut_assembly",), seeds=1, parallel_runs=2)
    first, second = legs(config)
    board = StageBoard(plan(config), "local")
    status = _StatusWriter(Storage(tmp_path), board)
    watcher = _LegWatcher([first, second], tmp_path, status, "here")
    try:
        train = leg_progress_files(first, tmp_path)["train"]
        train.parent.mkdir(parents=True)
        log = ProgressLog(train.parent)
        log.write("step", step=10, total_steps=100, loss=1.0)
        wait_for(lambda: board.status(f"train/{first.tag}").step == 10, 20.0, "train steps")
        assert board.status(f"train/{first.tag}").state == "running"
        assert board.status(f"train/{second.tag}").state == "pending"
        log.write("done", step=100, total_steps=100)
        wait_for(lambda: board.status(f"train/{first.tag}").state == "done", 20.0, "done")

        evaluation = leg_progress_files(first, tmp_path)["eval"]
        evaluation.parent.mkdir(parents=True)
        ProgressLog(evaluation.parent).write("rollout", step=50, total_steps=750)
        wait_for(lambda: board.status(f"eval/{first.tag}").step == 50, 20.0, "eval ticks")
        assert board.status(f"eval/{first.tag}").state == "running"
        assert board.status(f"eval/{second.tag}").state == "pending"
    finally:
        watcher.stop()
    snapshot = json.loads((tmp_path / "experiment_stages.json").read_text())
    states = {s["key"]: s["state"] for s in snapshot["stages"]}
    assert states[f"train/{second.tag}"] == "pending"
