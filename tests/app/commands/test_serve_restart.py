"""F4: ``gelloforce serve`` SIGKILLed mid-trial and started again (issue 11).

The first server's control process dies with it (PR_SET_PDEATHSIG) and takes the trial's
recording along; the second server starts a fresh control process on its defaults
(``fp``, ``k_f`` 0.015). Before anyone may command the rig, the second server must put the
trial's condition back on it, and say the trial was interrupted (its recording is lost),
so the experimenter restarts it under the right controller.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from tests.app.browser_support import start_serve, stop_serve
from tests.app.conftest import TLX_KEYS, login, run_session, study_body

pytestmark = pytest.mark.slow

PASSWORD = "restart-test-pass"


@contextmanager
def _client(base: str) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=base, timeout=30) as client:
        client.headers["X-CSRF-Token"] = login(client, password=PASSWORD)
        yield client


def _wait_ready(
    client: httpx.Client, predicate=lambda status: True, timeout_s: float = 120
) -> dict:
    deadline = time.monotonic() + timeout_s
    health: dict = {}
    while time.monotonic() < deadline:
        health = client.get("/api/control/health").json()
        if health["state"] == "ready" and health["status"] and predicate(health["status"]):
            return health
        time.sleep(0.3)
    raise AssertionError(f"rig never became ready: {health}")


def _act(client: httpx.Client, pid: int, action: str, **body: object) -> str:
    resp = client.post(f"/api/participants/{pid}/actions/{action}", json=body)
    assert resp.status_code == 200, resp.text
    return resp.json()["message"]


def _gone(pid: int, timeout_s: float = 30) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    raise AssertionError(f"process {pid} outlived the server that started it")


def test_server_sigkilled_mid_trial_restores_the_condition(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    # Both conditions differ from the control process's default (fp, 0.015).
    body = study_body(
        condition_a={"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.0},
        condition_b={"blind_label": "Controller B", "feedback_law": "fp", "k_f": 0.02},
        practice_duration_s=0,
    )
    proc, base = start_serve(data_dir, PASSWORD, control=True, log_name="serve1.log")
    try:
        with _client(base) as client:
            first = _wait_ready(client)
            assert first["status"]["controller"] == "fp" and first["status"]["k_f"] == 0.015
            sid = client.post("/api/studies", json=body).json()["id"]
            pid = client.post(
                f"/api/studies/{sid}/participants", json={"code": "P01", "consent": True}
            ).json()["id"]
            _act(client, pid, "start_practice")
            _act(client, pid, "end_practice")
            _act(client, pid, "engage")
            assert "controller: confirmed" in _act(client, pid, "start_trial")
            conditions = {("none", 0.0), ("fp", 0.02)}
            running = _wait_ready(  # the health poll runs every 0.5 s
                client, lambda s: (s["controller"], s["k_f"]) in conditions, timeout_s=10
            )["status"]
            law, k_f = running["controller"], running["k_f"]
            control_pid = first["pid"]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    _gone(control_pid)

    proc, base = start_serve(data_dir, PASSWORD, control=True, log_name="serve2.log")
    try:
        with _client(base) as client:
            health = _wait_ready(client)
            # Back on the trial's condition before the rig was open to anyone, not on the default.
            assert (health["status"]["controller"], health["status"]["k_f"]) == (law, k_f)
            assert any(e["text"].startswith("ready") for e in health["events"])
            step = client.get(f"/api/participants/{pid}").json()["next_step"]
            assert step["kind"] == "trial" and step["in_progress"]
            assert "recording was lost" in step["interrupted"]
            page = client.get(f"/participants/{pid}/session").text
            assert 'id="interrupted"' in page and "Restart the trial" in page
            assert "controller switch (after a rig restart): confirmed" in page
            assert law not in page.split('id="step"')[1].split("</section>")[0]  # blind
            refused = client.post(f"/api/participants/{pid}/actions/end_trial", json={})
            assert refused.status_code == 409 and "restart it" in refused.json()["detail"]

            _act(client, pid, "engage")  # the new control process starts disengaged
            assert "controller: confirmed" in _act(client, pid, "start_trial", restart=True)
            assert "episode saved" in _act(client, pid, "end_trial")
            run_session(
                client, pid, {1: dict.fromkeys(TLX_KEYS, 30), 2: dict.fromkeys(TLX_KEYS, 60)}
            )
    finally:
        stop_serve(proc)

    from gelloforce.episode import load_episode

    metas = [
        load_episode(path, load_images=False).metadata
        for path in sorted((data_dir / "episodes" / "studies").rglob("*.hdf5"))
    ]
    trials = [m for m in metas if m["phase"] == "trial"]
    assert len(trials) == 2  # the killed trial left no file, the restarted one did
    assert len(metas) == 4  # and one practice per condition
    first_trial = next(m for m in trials if m["period"] == 1)
    assert (first_trial["controller"], first_trial["k_f"]) == (law, k_f)
    assert first_trial["success"] is True and first_trial["success_labelled"] is True
    expected = {"A": ("none", 0.0), "B": ("fp", 0.02)}
    assert all((m["controller"], m["k_f"]) == expected[m["condition"]] for m in metas)
