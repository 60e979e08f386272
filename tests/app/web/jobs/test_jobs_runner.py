"""Job processes: real `gelloforce train` runs, cancel, queueing, recovery after a web restart."""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from gelloforce.app.web.db import upgrade_all
from gelloforce.app.web.jobs import JobParamsError, JobRunner
from gelloforce.app.web.jobs.procinfo import is_running, process_start_ticks
from gelloforce.app.web.models import Job
from gelloforce.studies.db import make_engine, session_factory

FINAL = ("succeeded", "failed", "cancelled", "lost")


@pytest.fixture
def sessions(tmp_path: Path) -> sessionmaker[Session]:
    url = f"sqlite:///{tmp_path / 'gelloforce.sqlite3'}"
    upgrade_all(url)
    engine = make_engine(url)
    yield session_factory(engine)
    engine.dispose()


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """Jobs inherit the environment: one torch thread on this shared 2-core machine."""
    monkeypatch.setenv("OMP_NUM_THREADS", "1")


def _runner(sessions: sessionmaker[Session], tmp_path: Path, **kwargs: object) -> JobRunner:
    return JobRunner(sessions, tmp_path / "jobs", cancel_grace_s=2.0, **kwargs)


def _wait(
    runner: JobRunner, job_id: int, done: Callable[[Job], bool], timeout_s: float = 120
) -> Job:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        runner.tick()
        job = runner.get(job_id)
        if done(job):
            return job
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} stuck at {runner.get(job_id).status}")


def test_train_on_a_missing_dataset_fails_with_the_reason(sessions, tmp_path) -> None:
    runner = _runner(sessions, tmp_path)
    job = runner.submit("train", {"data": str(tmp_path / "no-such-data")})
    assert job.status == "running" and job.pid and job.pgid == job.pid
    argv = json.loads(job.argv_json)
    assert argv[1:4] == ["-m", "gelloforce.app.cli", "train"] and "--out" in argv
    job = _wait(runner, job.id, lambda j: j.status in FINAL)
    # 2 once app/cli.py catches CommandError under `python -m app.cli` (see docs/web.md)
    assert job.status == "failed" and job.exit_code not in (0, None)
    assert "does not exist" in job.reason
    text, _ = runner.read_log(job.id)
    assert "does not exist" in text


def test_relative_data_dir_gives_the_jobs_own_failure_reason(
    sessions, tmp_path, monkeypatch
) -> None:
    """F5: with the default ./data a job runs in data/jobs/N; nothing may be relative to that."""
    monkeypatch.chdir(tmp_path)
    runner = JobRunner(sessions, Path("data/jobs"), cancel_grace_s=2.0)
    job = runner.submit("train", {"data": "data/episodes/operator"})
    argv = json.loads(job.argv_json)
    out = Path(argv[argv.index("--out") + 1])
    assert out.is_absolute() and out == tmp_path / "data" / "jobs" / str(job.id) / "run"
    assert Path(argv[argv.index("--data") + 1]).is_absolute()
    job = _wait(runner, job.id, lambda j: j.status in FINAL)
    assert job.status == "failed"
    assert "does not exist" in job.reason and "exit_code" not in job.reason, job.reason
    assert (tmp_path / "data" / "jobs" / str(job.id) / "exit_code").exists()
    assert not (tmp_path / "data" / "jobs" / str(job.id) / "data").exists()


def test_tiny_real_training_succeeds_with_progress(sessions, tmp_path) -> None:
    from gelloforce.episode.synthetic import write_synthetic_dataset

    data = tmp_path / "episodes"
    write_synthetic_dataset(data, 5, num_steps=40, cameras=("top",), image_hw=(24, 32))
    runner = _runner(sessions, tmp_path)
    job = runner.submit(
        "train", {"data": str(data), "inputs": "position+force", "preset": "small", "steps": 3}
    )
    job = _wait(runner, job.id, lambda j: j.status in FINAL, timeout_s=240)
    assert job.status == "succeeded", runner.read_log(job.id)[0][-2000:]
    progress = runner.progress(job.id)
    assert progress["points"] > 0 and progress["loss"] is not None and progress["step"] is not None


def test_cancel_and_reattach_after_a_web_restart(sessions, tmp_path) -> None:
    from gelloforce.episode.synthetic import write_synthetic_dataset

    data = tmp_path / "episodes"
    write_synthetic_dataset(data, 5, num_steps=40, cameras=("top",), image_hw=(24, 32))
    first = _runner(sessions, tmp_path)
    job = first.submit("train", {"data": str(data), "preset": "small", "steps": 1_000_000})
    # A new runner on the same database is what a restarted web process builds.
    second = _runner(sessions, tmp_path)
    second.recover()
    assert second.get(job.id).status == "running" and is_running(job.pid, job.proc_start_ticks)
    assert len(second.list()) == 1  # re-attached, not duplicated
    second.cancel(job.id)
    job = _wait(second, job.id, lambda j: j.status in FINAL)
    assert job.status == "cancelled" and job.reason == "cancelled by request"
    first.tick()  # the old runner's Popen is reaped too; its row stays cancelled
    assert first.get(job.id).status == "cancelled"
    with pytest.raises(ProcessLookupError):
        os.killpg(job.pgid, 0)


def test_queue_respects_the_concurrency_limit_and_queued_cancel(sessions, tmp_path) -> None:
    runner = _runner(sessions, tmp_path, max_concurrent=1)
    a = runner.submit("train", {"data": str(tmp_path / "a")})
    b = runner.submit("train", {"data": str(tmp_path / "b")})
    c = runner.submit("train", {"data": str(tmp_path / "c")})
    assert (a.status, b.status, c.status) == ("running", "queued", "queued")
    assert runner.cancel(c.id).status == "cancelled"
    _wait(runner, b.id, lambda j: j.status in FINAL)
    assert runner.get(a.id).status == "failed" and runner.get(c.id).pid is None


def test_recover_marks_dead_and_recycled_pids_lost(sessions, tmp_path) -> None:
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        ticks = process_start_ticks(sleeper.pid)
        with sessions.begin() as db:
            rows = [
                Job(
                    kind="train",
                    params_json="{}",
                    status="running",
                    pid=2**22 + 7,
                    proc_start_ticks=1,
                ),
                Job(
                    kind="train",
                    params_json="{}",
                    status="running",
                    pid=sleeper.pid,
                    proc_start_ticks=ticks,
                ),
                Job(
                    kind="train",
                    params_json="{}",
                    status="running",
                    pid=sleeper.pid,
                    proc_start_ticks=(ticks or 0) + 1,
                ),
            ]
            db.add_all(rows)
            db.flush()
            dead, alive, recycled = (r.id for r in rows)
        runner = _runner(sessions, tmp_path)
        runner.recover()
        assert (
            runner.get(dead).status == "lost" and "left no exit status" in runner.get(dead).reason
        )
        assert runner.get(alive).status == "running"
        assert runner.get(recycled).status == "lost"
        # The re-attached job ends; its wrapper left an exit status, so it is not "lost".
        runner.job_dir(alive).mkdir(parents=True)
        (runner.job_dir(alive) / "exit_code").write_text("0\n")
        sleeper.kill()
        sleeper.wait()
        assert _wait(runner, alive, lambda j: j.status in FINAL).status == "succeeded"
    finally:
        sleeper.kill()
        sleeper.wait()


def test_bad_parameters_are_refused_before_anything_runs(sessions, tmp_path) -> None:
    runner = _runner(sessions, tmp_path)
    with pytest.raises(JobParamsError, match="unknown job kind"):
        runner.submit("shell", {})
    with pytest.raises(JobParamsError, match="inputs"):
        runner.submit("train", {"data": "x", "inputs": "vision"})
    with pytest.raises(JobParamsError, match="cmd: Extra inputs are not permitted"):
        runner.submit("train", {"data": "x", "cmd": "rm -rf /"})
    assert runner.list() == []


def test_a_killed_wrapper_leaves_no_job_running_behind_it(sessions, tmp_path) -> None:
    """The wrapper killed with -9 (an OOM killer's choice, a stray kill): the job's own
    command is orphaned and would run on beside the next job the freed slot starts.
    When the runner reaps the wrapper, it ends what is left of the job's group."""
    import signal

    from gelloforce.episode.synthetic import write_synthetic_dataset

    data = tmp_path / "episodes"
    write_synthetic_dataset(data, 5, num_steps=40, cameras=("top",), image_hw=(24, 32))
    runner = _runner(sessions, tmp_path)
    job = runner.submit("train", {"data": str(data), "preset": "small", "steps": 1_000_000})
    children = Path(f"/proc/{job.pid}/task/{job.pid}/children")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not children.read_text().split():
        time.sleep(0.05)  # until the wrapper has started the training
    assert children.read_text().split(), "the wrapper never started its command"
    os.kill(job.pid, signal.SIGKILL)  # the wrapper only
    job = _wait(runner, job.id, lambda j: j.status in FINAL)
    assert job.status == "failed"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.killpg(job.pgid, 0)
        except ProcessLookupError:
            break  # the group is empty: the training went with its wrapper
        time.sleep(0.1)
    else:
        raise AssertionError("the job's training still runs after its wrapper was killed")
