"""The Ray backend on a real cluster on 127.0.0.1: a head and one worker node started
with ``ray start`` (benchmarks/_ray_cluster.py), the experiment driven through
``gelloforce experiment --backend ray`` as a user would.

Tiny experiments (two demonstrations, a few training steps, 24x32 images, one-second
rollouts) keep the module at a few minutes on a loaded 2-core machine; nothing here
measures time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gelloforce.learning.experiment import ExperimentConfig, run_experiment

pytest.importorskip("ray")

from benchmarks._ray_cluster import LocalRayCluster

pytestmark = pytest.mark.timeout(1200)

TASKS = ("nut_assembly", "door_opening")
#: Two tasks, both input sets, one seed: four cells, each recorded, trained, evaluated.
TINY = dict(
    tasks=TASKS,
    inputs=("position", "position+force"),
    seeds=1,
    rollouts=1,
    episodes=2,
    steps=12,
    cameras={"wrist": (24, 32)},
    rollout_seconds=1.0,
)


@pytest.fixture
def cluster(ray_cluster):
    """The session's cluster (tests/conftest.py): one for the whole test session."""
    return ray_cluster


def experiment_argv(out: str, address: str, *, tasks: str, inputs: str, steps: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "gelloforce.app.cli",
        "experiment",
        f"--tasks={tasks}",
        f"--inputs={inputs}",
        "--seeds=1",
        "--rollouts=1",
        "--episodes=2",
        f"--steps={steps}",
        "--cameras=wrist:24x32",
        "--max-seconds=1",
        "--workers=1",
        "--backend=ray",
        f"--ray-address={address}",
        f"--out={out}",
        "--no-progress-bar",
    ]


def start_driver(argv: list[str], cluster: LocalRayCluster, log: Path) -> subprocess.Popen:
    """The experiment's driver in its own process group, as the web app starts jobs."""
    return subprocess.Popen(
        argv,
        env={**cluster.env, "OMP_NUM_THREADS": "1"},
        stdin=subprocess.DEVNULL,
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def stages(out: Path) -> dict[str, dict]:
    path = out / "experiment_stages.json"
    try:
        return {s["key"]: s for s in json.loads(path.read_text())["stages"]}
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def wait_for(condition, what: str, timeout_s: float = 600.0, proc=None, log=None):
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            pytest.fail(
                f"driver ended ({proc.returncode}) before {what}:\n{log.read_text()[-4000:]}"
            )
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.5)


def test_stages_declare_their_resources_and_a_bounded_retry() -> None:
    """What each stage asks of Ray: CPUs for recording and rollouts, a GPU for training
    when there is one, reruns after a lost worker only (never after an exception)."""
    from gelloforce.learning.backends import RayBackend
    from gelloforce.learning.stages import plan

    record, train, evaluate = plan(ExperimentConfig(tasks=("nut_assembly",), episodes=2))[:3]
    backend = RayBackend(max_retries=3, train_gpus=1.0)
    for stage, gpus in ((record, 0.0), (train, 1.0), (evaluate, 0.0)):
        options = backend.options(None, stage)
        assert options["num_cpus"] == 1.0 and options["num_gpus"] == gpus
        assert options["max_retries"] == 3 and options["retry_exceptions"] is False
        assert options["name"] == stage.key  # the worker's process title: ray::<key>
    with pytest.raises(ValueError, match="max_retries"):
        RayBackend(max_retries=-1)


def _outcome(rollout: dict) -> dict:
    """A rollout's result without what depends on the machine (wall time, file paths)."""
    return {k: v for k, v in rollout.items() if k not in ("wall_duration_s", "path", "video")}


def test_table_on_ray_equals_the_local_backend(cluster, tmp_path):
    """Same seeds, same Table I: every stage a Ray task on the cluster, or all in this process.

    A one-second rollout rarely succeeds, so equal success rates alone would prove little:
    the trained weights and every rollout's outcome (steps, metrics, phases) must be the
    same too. Each Ray stage trains on its one CPU with one thread, and so does the local
    run here (tests/learning/conftest.py: one torch thread per test).
    """
    import torch

    from gelloforce.learning import checkpoint

    local = run_experiment(ExperimentConfig(**TINY), tmp_path / "local", progress=False)
    log = tmp_path / "ray.log"
    driver = start_driver(
        experiment_argv(
            str(tmp_path / "ray"),
            cluster.address,
            tasks="nut_assembly,door_opening",
            inputs="position,position+force",
            steps=12,
        ),
        cluster,
        log,
    )
    assert driver.wait(timeout=900) == 0, log.read_text()[-4000:]
    ray_out = tmp_path / "ray"
    for name in ("table1.md", "table1.csv"):
        assert (ray_out / name).read_text() == (tmp_path / "local" / name).read_text(), name
    assert (ray_out / "table1.png").stat().st_size > 1000
    report = json.loads((ray_out / "experiment_results.json").read_text())
    assert report["backend"] == "ray" and report["results"] == local["results"]
    assert report["rollout_counts"] == local["rollout_counts"]
    evals = sorted((tmp_path / "local" / "eval").glob("*.json"))
    assert len(evals) == 4
    for path in evals:
        here = json.loads(path.read_text())["rollouts"]
        there = json.loads((ray_out / "eval" / path.name).read_text())["rollouts"]
        assert [_outcome(r) for r in here] == [_outcome(r) for r in there], path.name
    policies = sorted((tmp_path / "local" / "runs").rglob(checkpoint.LAST_POLICY_NAME))
    assert len(policies) == 4
    for path in policies:
        here = checkpoint.load(path)["model"]
        there = checkpoint.load(ray_out / path.relative_to(tmp_path / "local"))["model"]
        assert here.keys() == there.keys()
        assert all(torch.equal(here[k], there[k]) for k in here), path
    board = stages(ray_out)
    assert len(board) == 2 + 4 * 2 and {s["state"] for s in board.values()} == {"done"}
    assert all(s["attempt"] == 1 and s["node_id"] for s in board.values())
    assert set(report["stage_overhead_s"]) == set(board)

    # Resuming skips finished stages: with one evaluation lost, only that one runs again
    # and every other stage is read back from storage.
    (ray_out / "eval" / "door_opening__position__seed0.json").unlink()
    again = subprocess.run(
        experiment_argv(
            str(ray_out),
            cluster.address,
            tasks="nut_assembly,door_opening",
            inputs="position,position+force",
            steps=12,
        ),
        env=cluster.env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    rerun = "eval/door_opening/position/seed0"
    assert json.loads((ray_out / "experiment_results.json").read_text())["stages_run"] == [rerun]
    states = {key: s["state"] for key, s in stages(ray_out).items()}
    assert states.pop(rerun) == "done" and set(states.values()) == {"reused"}
    assert (ray_out / "table1.md").read_text() == (tmp_path / "local" / "table1.md").read_text()


def test_lost_workers_mid_training_are_retried(cluster, tmp_path):
    """SIGKILL in the middle of a training stage, twice: first the stage's worker process
    (Ray reruns the task on the same node), then the whole worker node, raylet, agents and
    all (the rerun waits for a node with CPUs; the test adds one, as a lab's operator or
    an autoscaler would). The third attempt, the last that ``--max-retries 2`` allows,
    starts from a fresh scratch folder on the new node and the experiment completes.
    Storage as a file:// URL."""
    out = tmp_path / "killed"
    log = tmp_path / "driver.log"
    driver = start_driver(
        experiment_argv(
            f"file://{out}", cluster.address, tasks="nut_assembly", inputs="position", steps=60
        ),
        cluster,
        log,
    )
    key = "train/nut_assembly/position/seed0"

    def training(attempt: int) -> bool:
        status = stages(out).get(key, {})
        return status.get("attempt") == attempt and (status.get("step") or 0) >= 10

    try:
        wait_for(lambda: training(1), "training to be under way", proc=driver, log=log)
        (pid, _), *_ = [(p, t) for p, t in cluster.stage_processes().items() if key in t]
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: training(2), "the retried training to be under way", proc=driver, log=log)
        lost = stages(out)[key]["node_id"]
        assert pid not in cluster.stage_processes()
        cluster.add_worker(cluster.kill_worker())
        assert driver.wait(timeout=900) == 0, log.read_text()[-4000:]
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
    board = stages(out)
    assert board[key]["attempt"] == 3 and board[key]["state"] == "done"
    assert board[key]["node_id"] != lost
    assert board["record/nut_assembly"]["attempt"] == 1
    assert board["record/nut_assembly"]["node_id"] == lost
    progress = (out / "runs" / "nut_assembly" / "position" / "seed0" / "progress.jsonl").read_text()
    records = [json.loads(line) for line in progress.splitlines() if line.strip()]
    # One clean run: the published folder is the last attempt's alone, from its first step.
    assert [r["event"] for r in records].count("start") == 1 and records[-1]["event"] == "done"
    assert "| nut_assembly |" in (out / "table1.md").read_text()


def test_cancelled_experiment_leaves_no_running_tasks(cluster, tmp_path):
    """SIGTERM to the driver's process group (what the web app's cancel sends) while the
    worker node records both tasks at once and eight stages wait for them: every task is cancelled, running
    or not, so no stage process is left and Ray counts every CPU free again. (Cancelling
    a running training stage from the web app's job page: test_browser_jobs_ray.py.)"""
    out = tmp_path / "cancelled"
    log = tmp_path / "driver.log"
    driver = start_driver(
        experiment_argv(
            str(out),
            cluster.address,
            tasks="nut_assembly,door_opening",
            inputs="position,position+force",
            steps=100_000,
        ),
        cluster,
        log,
    )

    def recording() -> bool:
        board = stages(out)
        running = all(board.get(f"record/{t}", {}).get("state") == "running" for t in TASKS)
        return running and len(cluster.stage_processes()) == 2

    try:
        wait_for(
            recording,
            "both recordings to be under way",
            proc=driver,
            log=log,
        )
        os.killpg(driver.pid, signal.SIGTERM)
        assert driver.wait(timeout=300) == 130, log.read_text()[-4000:]
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
    wait_for(lambda: not cluster.stage_processes(), "the stage processes to end", 300)
    wait_for(lambda: (lambda c: c[0] == c[1])(cluster.free_cpus()), "the CPUs to be free", 300)
    board = stages(out)
    assert len(board) == 2 + 4 * 2 and {s["state"] for s in board.values()} == {"cancelled"}
    assert not (out / "data" / "nut_assembly" / "recording_summary.json").exists()


def test_failing_stage_is_reported_with_its_log_and_not_retried(cluster, tmp_path):
    """A stage that raises (no expert for the task) fails once, its log in the error and
    in storage; the stages after it are blocked, not run."""
    out = tmp_path / "failed"
    result = subprocess.run(
        experiment_argv(
            str(out), cluster.address, tasks="no_such_task", inputs="position", steps=5
        ),
        env=cluster.env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 2
    assert "record/no_such_task failed" in result.stderr
    assert "no scripted expert for 'no_such_task'" in result.stderr
    board = stages(out)
    assert board["record/no_such_task"]["state"] == "failed"
    assert board["record/no_such_task"]["attempt"] == 1
    assert board["train/no_such_task/position/seed0"]["state"] == "blocked"
    assert "no scripted expert" in (out / "logs" / "record__no_such_task.log").read_text()
