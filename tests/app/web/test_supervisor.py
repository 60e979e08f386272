"""The web process supervises the real simulated control process (app/web/supervisor.py).

Kill the control process in the middle of a study session: the console says so, the
process comes back on the study's controller, the session continues, and nothing that
was recorded is lost.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web import Settings, create_app
from gelloforce.control.messages import Engage
from tests.app.browser_support import free_port
from tests.app.conftest import ADMIN_PASSWORD, TLX_KEYS, login, run_session, study_body

pytestmark = pytest.mark.slow


def _wait_health(client: TestClient, predicate, timeout_s: float = 120) -> dict:
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        health = client.get("/api/control/health").json()
        seen.append(health["state"])
        if predicate(health):
            return health
        time.sleep(0.2)
    raise AssertionError(f"health never matched; states seen: {sorted(set(seen))}")


def _act(client: TestClient, pid: int, action: str, **body: object) -> str:
    resp = client.post(f"/api/participants/{pid}/actions/{action}", json=body)
    assert resp.status_code == 200, resp.text
    return resp.json()["message"]


def _settings(tmp_path: Path, **overrides: object) -> Settings:
    """The app with its real simulated control process on fresh ports, Viser off."""
    return Settings(
        data_dir=tmp_path / "data",
        viser_port=0,
        admin_password=ADMIN_PASSWORD,
        control_command=f"tcp://127.0.0.1:{free_port()}",
        control_telemetry=f"tcp://127.0.0.1:{free_port()}",
        **overrides,
    )


def test_control_process_killed_mid_session(tmp_path: Path) -> None:
    settings = _settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        client.headers["X-CSRF-Token"] = login(client)
        ready = _wait_health(client, lambda h: h["state"] == "ready" and h["status"])
        assert ready["status"]["sim"] is True and ready["status"]["rate_hz"] > 0
        for key in ("engaged", "overruns", "bus_errors", "measured_rate_hz"):
            assert key in ready["status"]

        with client.websocket_connect("/ws/telemetry?rate_hz=20") as ws:
            samples = [ws.receive_json() for _ in range(3)]
        assert all(
            len(x["tau_ext"]) == 7 and len(x["leader_goal_current_ma"]) == 8 for x in samples
        )
        assert samples[0]["tick"] < samples[-1]["tick"]

        sid = client.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
        pid = client.post(
            f"/api/studies/{sid}/participants", json={"code": "P01", "consent": True}
        ).json()["id"]
        assert "controller: confirmed" in _act(client, pid, "start_practice")
        _act(client, pid, "end_practice")
        # A measured trial needs the rig engaged (issue 30, item 3): refused, nothing started.
        refused = client.post(f"/api/participants/{pid}/actions/start_trial", json={})
        assert refused.status_code == 409 and "the rig is not engaged" in refused.json()["detail"]
        step = client.get(f"/api/participants/{pid}").json()["next_step"]
        assert step["kind"] == "trial" and not step["in_progress"]
        log = [(e["action"], e["outcome"]) for e in client.app.state.gf.rig_log]
        assert log[-1] == ("start trial", "refused: the rig is not engaged")  # nothing recorded
        assert "engaged" in _act(client, pid, "engage")
        assert "recording: started" in _act(client, pid, "start_trial")
        # What the rig runs for this trial (confirmed before the trial started).
        running = client.get("/api/control/health").json()["status"]
        law, k_f = running["controller"], running["k_f"]
        before = client.get(f"/api/participants/{pid}").json()

        # Past the writer's first flushes (every 50 rows), so the kill leaves steps to keep.
        _wait_health(client, lambda h: ((h["status"] or {}).get("episode_steps") or 0) >= 120)
        old_pid = ready["pid"]
        os.kill(old_pid, signal.SIGKILL)
        down = _wait_health(client, lambda h: h["state"] != "ready")
        assert "restarting" in down["description"] or down["state"] == "starting"
        page = client.get(f"/participants/{pid}/session")  # the console says so
        assert (
            "control process died; restarting" in page.text
            or "control process starting" in page.text
        )
        back = _wait_health(
            client, lambda h: h["state"] == "ready" and h["pid"] != old_pid and h["status"]
        )
        assert back["restarts"] >= 1
        assert any("exited (code -9)" in e["text"] for e in back["events"])
        # The killed trial's recording kept its flushed steps: an episode marked
        # interrupted, not an unlisted .partial (issue 28).
        from gelloforce.episode.reader import load_metadata, verify_episode

        trial_dir = settings.episodes_dir / "studies"
        assert not list(trial_dir.rglob("*.partial"))
        [salvaged] = [p for p in trial_dir.rglob("*.hdf5") if load_metadata(p).get("interrupted")]
        assert load_metadata(salvaged)["salvaged_steps"] >= 50 and verify_episode(salvaged)
        assert any("interrupted recording" in e["text"] for e in back["events"])
        # The restarted process was put back on the study's controller before anyone continued.
        _wait_health(
            client,
            lambda h: (
                (h["status"] or {}).get("controller") == law
                and abs(h["status"]["k_f"] - k_f) < 1e-9
            ),
        )
        page = client.get(f"/participants/{pid}/session").text
        assert "controller switch (after a rig restart): confirmed" in page
        log = client.app.state.gf.rig_log
        assert any(e.get("restart") and e["outcome"] == "confirmed" for e in log)

        # The session resumes where it was, but the trial's recording died with the old
        # process: the trial is marked interrupted and cannot simply be ended.
        after = client.get(f"/api/participants/{pid}").json()["next_step"]
        assert after["kind"] == before["next_step"]["kind"] == "trial" and after["in_progress"]
        assert "recording was lost" in after["interrupted"]
        assert "Restart the trial" in page and 'data-action="end_trial"' not in page
        refused = client.post(f"/api/participants/{pid}/actions/end_trial", json={})
        assert refused.status_code == 409 and "interrupted" in refused.json()["detail"]
        _act(client, pid, "engage")  # the restarted process starts disengaged
        assert "recording: started" in _act(client, pid, "start_trial", restart=True)
        assert "episode saved" in _act(client, pid, "end_trial")
        run_session(client, pid, {1: dict.fromkeys(TLX_KEYS, 35), 2: dict.fromkeys(TLX_KEYS, 65)})
        assert client.get(f"/api/participants/{pid}").json()["next_step"]["kind"] == "done"

    from gelloforce.studies.db import make_engine, session_factory
    from gelloforce.studies.models import Participant

    engine = make_engine(settings.db_url)
    with session_factory(engine)() as db:
        participant = db.get(Participant, pid)
        sessions = sorted(participant.sessions, key=lambda s: s.period)
        assert all(s.practice_started_at and s.trial_ended_at and s.success for s in sessions)
        assert len(participant.tlx_responses) == 2
        kinds = sorted(r.kind for s in sessions for r in s.recordings)
        assert kinds == ["episode", "episode", "practice", "practice"]
        recorded = [(s.condition, r.kind, r.path) for s in sessions for r in s.recordings]
    engine.dispose()
    from gelloforce.episode import load_episode

    for condition, kind, path in recorded:  # the controller the rig ran, the entered outcome
        meta = load_episode(path, load_images=False).metadata
        assert (meta["controller"], meta["k_f"]) == (condition.feedback_law, condition.k_f)
        assert meta["phase"] == ("trial" if kind == "episode" else "practice")
        if kind == "episode":
            assert meta["success"] is True and meta["success_labelled"] is True


@pytest.mark.parametrize(
    "kwargs",
    [
        {"backoff_initial_s": 0},
        {"backoff_initial_s": 5, "backoff_max_s": 1},
        {"ready_timeout_s": 0},
    ],
)
def test_supervisor_config_refuses_nonsense(kwargs: dict, tmp_path: Path) -> None:
    from gelloforce.app.web.supervisor import SupervisorConfig

    with pytest.raises(ValueError):
        SupervisorConfig("tcp://127.0.0.1:1", "tcp://127.0.0.1:2", tmp_path, **kwargs)


def test_commands_without_a_rig_say_it_is_offline(tmp_path: Path) -> None:
    from gelloforce.app.web.supervisor import ControlSupervisor, RigOffline, SupervisorConfig

    rig = ControlSupervisor(SupervisorConfig("tcp://127.0.0.1:1", "tcp://127.0.0.1:2", tmp_path))
    with pytest.raises(RigOffline, match="start_control is off"):
        rig.call(Engage())
    assert rig.health()["state"] == "offline"


def test_practice_goes_on_after_a_control_restart(tmp_path: Path) -> None:
    """A practice has no measurement to lose: back on its controller, it records anew."""
    settings = _settings(tmp_path)
    body = study_body(
        condition_a={"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.0},
        condition_b={"blind_label": "Controller B", "feedback_law": "fp", "k_f": 0.02},
    )
    with TestClient(create_app(settings)) as client:
        client.headers["X-CSRF-Token"] = login(client)
        ready = _wait_health(client, lambda h: h["state"] == "ready" and h["status"])
        sid = client.post("/api/studies", json=body).json()["id"]
        pid = client.post(
            f"/api/studies/{sid}/participants", json={"code": "P01", "consent": True}
        ).json()["id"]
        assert "recording: started" in _act(client, pid, "start_practice")
        conditions = {("none", 0.0), ("fp", 0.02)}  # either differs from the default
        running = _wait_health(  # the status poll runs every 0.5 s
            client,
            lambda h: (
                ((h["status"] or {}).get("controller"), (h["status"] or {}).get("k_f"))
                in conditions
            ),
        )
        law, k_f = running["status"]["controller"], running["status"]["k_f"]
        os.kill(ready["pid"], signal.SIGKILL)
        _wait_health(
            client,
            lambda h: (
                h["state"] == "ready"
                and h["pid"] != ready["pid"]
                and h["status"]
                and (h["status"]["controller"], h["status"]["k_f"]) == (law, k_f)
                and h["status"]["recording"]
            ),
        )
        step = client.get(f"/api/participants/{pid}").json()["next_step"]
        assert step["kind"] == "practice" and step["in_progress"] and step["interrupted"] is None
        assert "episode saved" in _act(client, pid, "end_practice")
    from gelloforce.episode import list_episodes, load_episode

    (path,) = list_episodes(
        settings.data_dir / "episodes" / "studies" / str(sid) / "P01" / "practice"
    )
    episode = load_episode(path)
    meta = episode.metadata
    assert (meta["controller"], meta["k_f"], meta["phase"]) == (law, k_f, "practice")
    assert episode.images == {} and "record_images" not in meta  # study_images is off


def test_a_control_process_that_stops_answering_shows_and_then_clears(tmp_path: Path) -> None:
    """A stalled control process (SIGSTOP, as a machine swapping to death would look) is
    not "ready" with a green badge: health lists it under degraded; once it answers
    again the complaint and the status error beside it are gone (issue 30, item 10)."""
    settings = _settings(tmp_path, control_cameras="")
    with TestClient(create_app(settings)) as client:
        login(client)
        ready = _wait_health(client, lambda h: h["state"] == "ready" and h["status"])
        os.kill(ready["pid"], signal.SIGSTOP)
        try:
            stalled = _wait_health(client, lambda h: h["degraded"], timeout_s=60)
            assert "has not answered 'status'" in stalled["degraded"][0]
            assert "degraded" in stalled["description"]
            _wait_health(client, lambda h: (h["last_error"] or "").startswith("status: "), 60)
        finally:
            os.kill(ready["pid"], signal.SIGCONT)
        back = _wait_health(
            client, lambda h: not h["degraded"] and h["last_error"] is None, timeout_s=60
        )
        assert back["state"] == "ready" and back["pid"] == ready["pid"]


def _wait_supervisor(rig, predicate, timeout_s: float = 120) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        health = rig.health()
        if predicate(health):
            return health
        time.sleep(0.1)
    raise AssertionError(f"health never matched; last: {rig.health()}")


def test_a_restarted_process_never_shows_the_dead_ones_status(tmp_path: Path) -> None:
    """Beside a restarted process's pid, health shows its own status or none: the dead
    one's last answer (recording, its controller) used to pass for the new one's until the
    next poll, and a study that read "recording" stopped an episode nobody recorded.

    The real control process, its status polled by hand only (the poll thread's period
    is an hour), so each answer shown is one this test asked for."""
    from gelloforce.app.web.main import _control_client_factory
    from gelloforce.app.web.supervisor import ControlSupervisor, SupervisorConfig

    settings = _settings(tmp_path)
    config = SupervisorConfig(
        settings.control_command,
        settings.control_telemetry,
        settings.data_dir,
        status_period_s=3600.0,
    )
    rig = ControlSupervisor(config, _control_client_factory(settings))
    rig.start()
    try:
        first = _wait_supervisor(rig, lambda h: h["state"] == "ready")
        assert first["status"] is None and first["status_age_s"] is None  # nobody asked yet
        rig.poll_status()
        asked = rig.health()
        assert asked["status"]["sim"] is True and asked["status_age_s"] is not None
        os.kill(first["pid"], signal.SIGKILL)
        back = _wait_supervisor(
            rig, lambda h: h["state"] == "ready" and h["pid"] not in (None, first["pid"])
        )
        assert back["status"] is None and back["status_age_s"] is None  # not the dead one's
        rig.poll_status()
        now = rig.health()
        assert now["status"] is not None and now["pid"] == back["pid"]  # its own answer
    finally:
        rig.stop()
