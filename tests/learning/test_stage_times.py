"""An experiment's cost survives the sittings it is run in: a sitting killed with
SIGKILL part-way through a training is counted, and the report of the sitting that
finishes gives every stage's seconds, not only those of the stages it ran itself."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from gelloforce.learning.stage_times import (
    RECORD_TIMES,
    SITTINGS_FILE,
    describe_cost,
    training_seconds,
)
from gelloforce.learning.stages import training_done
from tests.waiting import wait_for

#: The toy experiment of test_experiment.py, as the CLI takes it: one task, one input set.
ARGV = [
    "experiment",
    "--tasks",
    "nut_assembly",
    "--inputs",
    "position",
    "--seeds",
    "1",
    "--rollouts",
    "1",
    "--episodes",
    "2",
    "--preset",
    "small",
    "--steps",
    "20",
    "--cameras",
    "wrist:24x32",
    "--max-seconds",
    "0.5",
    "--select-rollouts",
    "1",
    "--snapshots",
    "1",
    "--no-progress-bar",
]


def _records(records: list[dict[str, object]]) -> str:
    return "\n".join(json.dumps(r) for r in records) + "\n"


def test_training_seconds_adds_every_segment_and_skips_a_torn_line():
    progress = _records(
        [
            {"event": "start", "step": 0, "resumed": False},
            {"event": "step", "step": 10, "elapsed_s": 4.0},
            {"event": "step", "step": 20, "elapsed_s": 9.5},  # killed here
            {"event": "start", "step": 20, "resumed": True},
            {"event": "step", "step": 30, "elapsed_s": 3.0},
            {"event": "done", "step": 30},
        ]
    )
    assert training_seconds(progress) == 12.5
    assert training_seconds(progress + '{"event": "step", "elapsed') == 12.5
    assert training_seconds("") == 0.0


def test_training_seconds_count_setup_and_the_final_save_where_recorded():
    """A segment that ended counts its whole call (``wall_s``: data loading and the
    final save included); one killed counts its setup and its last step."""
    progress = _records(
        [
            {"event": "start", "step": 0, "setup_s": 30.0},
            {"event": "step", "step": 10, "elapsed_s": 4.0},  # killed here: 30 + 4
            {"event": "start", "step": 0, "resumed": True, "setup_s": 20.0},
            {"event": "step", "step": 30, "elapsed_s": 10.0},
            {"event": "done", "step": 30, "wall_s": 33.0},  # not 20 + 10: the save too
        ]
    )
    assert training_seconds(progress) == 34.0 + 33.0


def _kill_when(
    cmd: list[str], env: dict[str, str], log_path: Path, ready: Callable[[], bool], what: str
) -> None:
    """Start a sitting of ``cmd`` and SIGKILL its process group once ``ready()`` holds."""
    with log_path.open("w") as log:
        sitting = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )

        def under_way() -> bool:
            assert sitting.poll() is None, log_path.read_text()[-3000:]
            return ready()

        try:
            wait_for(under_way, 600, what)
        finally:
            with contextlib.suppress(ProcessLookupError):  # it may have ended: say why above
                os.killpg(sitting.pid, signal.SIGKILL)
            sitting.wait(timeout=60)


@pytest.mark.timeout(600)  # three sittings of a real experiment (about 1-2 min under load)
def test_a_killed_sitting_is_counted_and_every_stage_keeps_its_seconds(tmp_path):
    """A sitting killed in its training before the first checkpoint, a second that
    finishes, a third with nothing left to do. (A training killed after a checkpoint
    resumes from it: tests/learning/test_train.py; its segments add up:
    ``training_seconds`` above.)"""
    out = tmp_path / "exp"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [sys.executable, "-m", "gelloforce.app.cli", *ARGV, "--out", str(out)]
    run_dir = out / "runs" / "nut_assembly" / "position" / "seed0"
    progress = run_dir / "progress.jsonl"

    def under_way() -> bool:
        lines = progress.read_text().splitlines() if progress.exists() else []
        return any('"elapsed_s"' in line for line in lines)

    # Killed once the training has logged a step (of 20; a checkpoint is written at the
    # last): usually before any checkpoint, so the next sitting starts the training again
    # instead of refusing its folder. Where the kill lands depends on the machine, so
    # what follows is checked for wherever it landed.
    _kill_when(cmd, env, tmp_path / "killed.log", under_way, "the training to be under way")
    restarted = not (run_dir / "checkpoint_last.pt").exists()
    trained = (not restarted) and training_done(progress.read_text())
    assert not (out / SITTINGS_FILE).exists()  # a killed sitting writes nothing on its way out

    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert restarted == (
        "the earlier training left no checkpoint; starting it again" in second.stdout
    )
    assert "over 2 sitting(s)" in second.stdout

    report = json.loads((out / "experiment_results.json").read_text())
    first, finished = report["sittings"]
    # The second sitting recorded the first at its start, from the status file it left.
    assert (first["finished"], finished["finished"]) == (False, True)
    assert first["wall_s"] > 0 and finished["started_at"] > first["last_seen"]
    assert report["total_wall_s"] == first["wall_s"] + finished["wall_s"]
    assert len(report["legs_wall_s"]) == 1  # only the second sitting reported
    # The recording ran in the killed sitting: its seconds came from the data folder.
    assert "record/nut_assembly" not in report["stages_run"]
    recorded = [
        json.loads(line)
        for line in (out / "data" / "nut_assembly" / RECORD_TIMES).read_text().splitlines()
    ]
    assert len(recorded) == 1
    assert report["timings_s"]["record/nut_assembly"] == recorded[0]["seconds"]
    tag = "nut_assembly/position/seed0"
    records = [json.loads(line) for line in progress.read_text().splitlines()]
    starts = [r["event"] for r in records].count("start")
    assert starts == (1 if restarted or trained else 2) and records[-1]["event"] == "done"
    assert report["timings_s"][f"train/{tag}"] == training_seconds(progress.read_text()) > 0
    assert report["timings_s"][f"eval/{tag}"] > 0 and report["timings_s"][f"select/{tag}"] > 0
    stored = json.loads((out / "eval" / "nut_assembly__position__seed0.json").read_text())
    assert stored["timings_s"] == {
        k: report["timings_s"][k] for k in (f"select/{tag}", f"eval/{tag}")
    }

    # A third call with nothing left to do: no stage runs, the costs stay, one more sitting.
    third = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    again = json.loads((out / "experiment_results.json").read_text())
    assert again["stages_run"] == [] and again["timings_s"] == report["timings_s"]
    assert again["sittings"][:2] == report["sittings"] and len(again["sittings"]) == 3
    cost = (out / "experiment_cost.md").read_text()
    assert cost.startswith("Cost: ") and "over 3 sitting(s) (1 ended early and resumed)" in cost
    assert "training" in cost and "report rollouts" in cost


def test_cost_paragraph_names_each_kind_and_the_killed_sittings():
    text = describe_cost(
        {
            "record/a": 60.0,
            "train/a/p/seed0": 3600.0,
            "train/a/p/seed1": 1800.0,
            "eval/a/p/seed0": 120.0,
        },
        [
            {"started_at": 0.0, "last_seen": 7200.0, "wall_s": 7200.0, "finished": False},
            {"started_at": 8000.0, "last_seen": 9800.0, "wall_s": 1800.0, "finished": True},
        ],
    )
    assert text.startswith(
        "Cost: 2.50 h of wall time over 2 sitting(s) (1 ended early and resumed)"
    )
    assert "training 1.50 h over 2 (median 45.0 min)" in text
    assert "recording 0.02 h over 1" in text and "report rollouts" in text
    assert "selection" not in text
