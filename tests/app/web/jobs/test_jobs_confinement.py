"""Issue 12, F11 and F10 (children): job paths stay in the data directory; children get no secrets."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web.child_env import child_env
from gelloforce.app.web.jobs import JobParamsError
from gelloforce.app.web.jobs.paths import confine_params
from gelloforce.app.web.settings import Settings


@pytest.mark.parametrize(
    ("kind", "params", "field"),
    [
        ("train", {"data": "/etc"}, "data"),
        ("train", {"data": "../../../../etc"}, "data"),
        ("train", {"data": "~"}, "data"),
        ("eval", {"run": "/tmp"}, "run"),
        ("train", {"data": "link-out"}, "data"),
        ("eval", {"run": "episodes/../../x"}, "run"),
    ],
)
def test_f11_job_paths_outside_the_data_dir_get_422(
    authed: TestClient, settings: Settings, kind: str, params: dict, field: str
) -> None:
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    link = settings.data_dir / "link-out"
    if not link.is_symlink():
        link.symlink_to("/etc")
    resp = authed.post("/api/jobs", json={"kind": kind, "params": params})
    assert resp.status_code == 422, resp.text
    assert field in resp.json()["detail"] and "outside the data directory" in resp.json()["detail"]
    assert authed.get("/api/jobs").json() == []


def test_f11_paths_inside_are_given_to_the_job_resolved(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "episodes" / "nut").mkdir(parents=True)
    out = confine_params({"data": "episodes/nut", "seed": 1}, data)
    assert out == {"data": str((data / "episodes" / "nut").resolve()), "seed": 1}
    assert confine_params({"run": str(data / "jobs" / "3" / "run")}, data)["run"].startswith(
        str(data.resolve())
    )


def test_f11_a_queued_job_whose_folder_became_a_symlink_out_does_not_start(
    authed: TestClient, settings: Settings
) -> None:
    runner = authed.app.state.gf.jobs
    from gelloforce.episode.synthetic import write_synthetic_dataset

    data = settings.data_dir / "episodes" / "later"
    write_synthetic_dataset(data, 2, num_steps=10, cameras=("top",), image_hw=(8, 8))
    runner.max_concurrent = 0  # keep it queued
    job = runner.submit("train", {"data": "episodes/later"})
    assert job.status == "queued"
    shutil.rmtree(data)
    data.symlink_to("/etc")
    runner.max_concurrent = 1
    runner.tick()
    job = runner.get(job.id)
    assert job.status == "failed" and "outside the data directory" in job.reason


def test_f11_f10_jobs_get_a_minimal_environment_without_secrets(
    authed: TestClient, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("GELLOFORCE_ADMIN_PASSWORD", "s3cret-admin")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "leak")
    seen: list[dict[str, str]] = []
    real = subprocess.Popen

    def recording(*args, **kwargs):
        seen.append(kwargs["env"])
        return real(*args, **kwargs)

    monkeypatch.setattr("gelloforce.app.web.jobs.runner.subprocess.Popen", recording)
    job_id = authed.post("/api/jobs", json={"kind": "train", "params": {"data": "none"}}).json()[
        "id"
    ]
    deadline = time.monotonic() + 60
    while authed.get(f"/api/jobs/{job_id}").json()["status"] in ("queued", "running"):
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert seen, "the job was not started"
    env = seen[0]
    assert "s3cret-admin" not in json.dumps(env) and "AWS_SECRET_ACCESS_KEY" not in env
    assert not any(k.startswith("GELLOFORCE_") for k in env)
    assert "PATH" in env  # and no PYTHONPATH patched in: the interpreter has gelloforce


def test_f10_control_child_gets_no_secrets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from gelloforce.app.web.supervisor import ControlSupervisor, SupervisorConfig

    monkeypatch.setenv("GELLOFORCE_ADMIN_PASSWORD", "s3cret-admin")
    seen: list[dict[str, str]] = []

    def refuse(*args, **kwargs):
        seen.append(kwargs["env"])
        raise OSError("not started in this test")

    monkeypatch.setattr("gelloforce.app.web.supervisor.subprocess.Popen", refuse)
    sup = ControlSupervisor(SupervisorConfig("tcp://127.0.0.1:1", "tcp://127.0.0.1:2", tmp_path))
    assert sup._spawn_and_wait(tmp_path / "control.log") is False
    assert seen and not any(k.startswith("GELLOFORCE_") for k in seen[0])
    assert "s3cret-admin" not in json.dumps(seen[0])


def test_f10_child_env_is_an_allow_list() -> None:
    env = child_env({"PATH": "/bin", "GELLOFORCE_SECRET_KEY": "k", "LC_ALL": "C", "TOKEN": "t"})
    assert env["PATH"] == "/bin" and env["LC_ALL"] == "C"
    assert "GELLOFORCE_SECRET_KEY" not in env and "TOKEN" not in env


def test_f11_confine_reports_the_field(tmp_path: Path) -> None:
    with pytest.raises(JobParamsError, match="^run: "):
        confine_params({"run": "/"}, tmp_path)
