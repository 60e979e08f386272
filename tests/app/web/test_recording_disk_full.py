"""Issue 28's disk-full flow with the real control process: record until the disk is full.

On a real, small file system the test mounts (a tmpfs holding the whole data folder: the
database, control.log, the episodes), the simulated rig records an operator episode with
its two cameras, then records again with almost no space left. The writer meets the full
disk mid-episode; the rig stays controllable (e-stop answers within the client's 1 s),
health and the stop say why in words naming the folder and its free space, the rows of
the aborted recording stay in its ``.partial`` (named in the reason) and salvage makes
them an episode once there is space, freeing the space brings recording back without a
restart, and the episode saved before is intact.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web import Settings, create_app
from gelloforce.control.recording_worker import RESERVE_BYTES
from gelloforce.episode.reader import load_episode, load_metadata, verify_episode
from gelloforce.episode.salvage import salvage_partial
from tests.app.browser_support import free_port
from tests.app.conftest import ADMIN_PASSWORD, login
from tests.app.small_disk import fill_disk, mounted_tmpfs
from tests.waiting import wait_for

pytestmark = pytest.mark.slow
#: Space left after filling: the recorder's reserve and a second or two of rows.
LEFT_BYTES = RESERVE_BYTES + 1024 * 1024


@pytest.fixture
def small_data_dir(tmp_path: Path) -> Iterator[Path]:
    with mounted_tmpfs(tmp_path / "small", "64m") as mount:
        yield mount


def _health(client: TestClient) -> dict:
    return client.get("/api/control/health").json()


def _status(client: TestClient) -> dict:
    return _health(client)["status"] or {}


def _post(client: TestClient, path: str, **body: object):
    return client.post(f"/api/control/{path}", json=body)


def _record(client: TestClient, steps: int) -> dict:
    """Record an operator episode of at least ``steps`` rows; the stop's reply."""
    started = _post(client, "episode/start")
    assert started.status_code == 200, started.text
    wait_for(lambda: _status(client).get("episode_steps", 0) >= steps, 60, "rows recorded")
    stopped = _post(client, "episode/stop", success=True)
    assert stopped.status_code == 200, stopped.text
    return stopped.json()["reply"]


def _leave_free(folder: Path, left: int) -> Path:
    """Fill ``folder``'s file system, then give back ``left`` bytes."""
    filler = fill_disk(folder)
    os.truncate(filler, max(0, filler.stat().st_size - left))
    return filler


def test_recording_until_the_disk_is_full(small_data_dir: Path) -> None:
    data_dir = small_data_dir / "data"
    settings = Settings(
        data_dir=data_dir,
        viser_port=0,
        admin_password=ADMIN_PASSWORD,
        control_command=f"tcp://127.0.0.1:{free_port()}",
        control_telemetry=f"tcp://127.0.0.1:{free_port()}",
    )
    with TestClient(create_app(settings)) as client:
        client.headers["X-CSRF-Token"] = login(client)
        wait_for(lambda: _health(client)["state"] == "ready" and _status(client), 180, "ready")
        assert _post(client, "engage").status_code == 200
        first = _record(client, 60)
        saved = Path(first["path"])
        assert verify_episode(saved) and first["steps"] >= 60

        filler = _leave_free(small_data_dir, LEFT_BYTES)
        assert _post(client, "episode/start").status_code == 200
        wait_for(
            lambda: _status(client).get("recording_aborted") is not None,
            120,
            "the recording met the full disk",
        )
        why = _status(client)["recording_aborted"]
        assert why.startswith("recording aborted after ")
        assert "the data disk is full" in why and str(data_dir) in why and "MiB free" in why
        health = _health(client)
        assert any("the data disk is full" in d for d in health["degraded"]), health
        assert "the data disk is full" in health["description"]

        # The rig stays controllable: the e-stop is answered (the client waits 1 s).
        estop = _post(client, "estop")
        assert estop.status_code == 200, estop.text
        assert estop.json()["reply"]["estop"] is True
        wait_for(lambda: _status(client)["estop"] and not _status(client)["engaged"], 10, "held")
        # Stopping the failed recording says why, not "Empty".
        stop = _post(client, "episode/stop", success=True)
        assert stop.status_code == 409 and "the data disk is full" in stop.json()["detail"]
        # The rows recorded until the disk filled are kept, where the reason says.
        [partial] = saved.parent.glob("*.partial")
        steps = int(why.removeprefix("recording aborted after ").split(" ", 1)[0])
        assert f"steps are kept in {partial}" in why and "gelloforce dataset salvage" in why

        # Space again: the kept rows become an episode, recording works, no restart.
        pid = health["pid"]
        filler.unlink()
        salvaged = salvage_partial(partial)
        assert salvaged.episode is not None and 0 < salvaged.steps <= steps, salvaged
        assert verify_episode(salvaged.episode)
        assert load_episode(salvaged.episode).metadata["interrupted"] is True
        assert _post(client, "clear-estop").status_code == 200
        assert _post(client, "engage").status_code == 200
        again = _record(client, 60)
        assert verify_episode(Path(again["path"]))
        assert _health(client)["pid"] == pid
        wait_for(lambda: not _health(client)["degraded"], 10, "health clear again")
        # The episode saved before the disk filled is as it was.
        assert verify_episode(saved) and load_metadata(saved)["success"] is True
