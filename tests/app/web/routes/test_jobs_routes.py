"""Jobs API and pages (app/web/routes/api/jobs.py, routes/pages/jobs.py)."""

from __future__ import annotations

import re
import time

from fastapi.testclient import TestClient


def _settle(client: TestClient, job_id: int, timeout_s: float = 90) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        client.app.state.gf.jobs.tick()
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(0.3)
    raise AssertionError("job did not finish")


def test_launch_follow_and_refuse_cancel_of_a_finished_job(authed: TestClient, tmp_path) -> None:
    kinds = {k["name"] for k in authed.get("/api/jobs/kinds").json()}
    assert kinds == {"train", "eval", "experiment"}
    resp = authed.post("/api/jobs", json={"kind": "train", "params": {"data": "episodes/none"}})
    assert resp.status_code == 201, resp.text
    job = _settle(authed, resp.json()["id"])
    assert job["status"] == "failed" and "does not exist" in job["reason"]
    assert [j["id"] for j in authed.get("/api/jobs").json()] == [job["id"]]
    log = authed.get(f"/api/jobs/{job['id']}/log").json()
    assert "does not exist" in log["text"] and log["next_offset"] > 0
    assert authed.get(f"/api/jobs/{job['id']}/log?offset={log['next_offset']}").json()["text"] == ""
    progress = authed.get(f"/api/jobs/{job['id']}/progress").json()
    assert progress["points"] == 0 and progress["step"] is None
    refused = authed.post(f"/api/jobs/{job['id']}/cancel")
    assert refused.status_code == 409 and "already failed" in refused.json()["detail"]


def test_bad_job_requests_get_clear_4xx(authed: TestClient) -> None:
    unknown = authed.post("/api/jobs", json={"kind": "bash", "params": {}})
    assert unknown.status_code == 422 and "unknown job kind" in unknown.json()["detail"]
    missing = authed.post("/api/jobs", json={"kind": "train", "params": {}})
    assert missing.status_code == 422 and "data" in missing.json()["detail"]
    assert authed.get("/api/jobs/12345").status_code == 404


def test_jobs_page_launches_through_the_form(authed: TestClient, tmp_path) -> None:
    page = authed.get("/jobs")
    assert page.status_code == 200 and 'id="launch-train"' in page.text
    # An optional field without a value is empty, not the text "None" (refused as steps).
    assert 'value="None"' not in page.text
    assert re.search(r'name="train.steps" value=""', page.text)
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', page.text).group(1)
    form = {
        "csrf_token": csrf,
        "kind": "train",
        "train.data": "episodes/x",
        "train.seed": "3",
    }
    resp = authed.post("/jobs", data=form, follow_redirects=False)
    assert resp.status_code == 303 and resp.headers["location"].startswith("/jobs/")
    job_id = int(resp.headers["location"].rsplit("/", 1)[1])
    assert authed.get(f"/api/jobs/{job_id}").json()["params"]["seed"] == 3
    assert authed.get(resp.headers["location"]).status_code == 200
    _settle(authed, job_id)


def test_training_on_one_episode_is_refused_before_it_launches(
    authed: TestClient, settings
) -> None:
    """Issue 30 item 14: a run needs 2 successful episodes; with one the job could only
    fail after launching, so the request is refused and no job exists."""
    from gelloforce.episode.synthetic import write_synthetic_dataset

    write_synthetic_dataset(
        settings.data_dir / "episodes" / "one", 1, num_steps=10, image_hw=(8, 8)
    )
    resp = authed.post("/api/jobs", json={"kind": "train", "params": {"data": "episodes/one"}})
    assert resp.status_code == 422, resp.text
    assert "1 successful episode(s) in one" in resp.json()["detail"]
    assert "at least 2" in resp.json()["detail"]
    assert authed.get("/api/jobs").json() == []


def test_the_experiment_form_carries_table_i_v5s_options(authed: TestClient) -> None:
    """The form offers what results/table1_cpu_v5 was run with (flags as checkboxes, a
    hint under each field) and its job is queued with them; nothing is launched here
    (no tick), the queued job is cancelled."""
    page = authed.get("/jobs")
    for name in (
        "dart",
        "miss_fraction",
        "miss_tasks",
        "select_rollouts",
        "ensemble_decay",
        "parallel_runs",
    ):
        assert f'name="experiment.{name}"' in page.text, name
    for flag in ("diagnostic", "paper_protocol"):
        assert re.search(rf'type="checkbox" name="experiment.{flag}" value="true"', page.text)
    assert "the expert&#39;s own (0)" in page.text  # the placeholder of an unset option
    assert "the unit of replication" in page.text  # a field's hint
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', page.text).group(1)
    form = {
        "csrf_token": csrf,
        "kind": "experiment",
        "experiment.dart": "0.5",
        "experiment.miss_fraction": "0.2",
        "experiment.miss_tasks": "drawer_opening,whiteboard_erasing",
        "experiment.select_rollouts": "10",
        "experiment.ensemble_decay": "0.1",
        # A ticked box sends its hidden "false" and then "true"; an unticked one "false".
        "experiment.diagnostic": ["false", "true"],
        "experiment.paper_protocol": "false",
    }
    resp = authed.post("/jobs", data=form, follow_redirects=False)
    assert resp.status_code == 303, resp.text
    job_id = int(resp.headers["location"].rsplit("/", 1)[1])
    params = authed.get(f"/api/jobs/{job_id}").json()["params"]
    assert (params["dart"], params["miss_fraction"], params["select_rollouts"]) == (0.5, 0.2, 10)
    assert params["miss_tasks"] == "drawer_opening,whiteboard_erasing"
    assert params["diagnostic"] is True and params["paper_protocol"] is False
    assert authed.post(f"/api/jobs/{job_id}/cancel").status_code == 200
