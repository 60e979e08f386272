"""Issue 12, F10: link tokens never reach the access log; the database is private (0600)."""

from __future__ import annotations

import stat
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web.access_log import redact_path
from tests.app.web.test_access_log import _app, _get, log_once_it_has


@pytest.fixture
def access_log(tmp_path: Path) -> Path:
    return tmp_path / "access.log"


@pytest.fixture
def server(access_log: Path) -> Iterator[str]:
    """A real uvicorn with ``serve``'s log config, its access log going to a file."""
    import threading

    import uvicorn

    from gelloforce.app.web.access_log import uvicorn_log_config
    from tests.app.browser_support import free_port

    port = free_port()
    log_config = uvicorn_log_config()
    handler = log_config["handlers"]["access"]
    handler.pop("stream")
    handler.update({"class": "logging.FileHandler", "filename": str(access_log)})
    app = _app()

    @app.get("/tlx/{token}")
    def page(token: str) -> dict[str, str]:
        return {}

    @app.post("/api/tlx/{token}")
    def submit(token: str) -> dict[str, str]:
        return {}

    srv = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_config=log_config, log_level="info")
    )
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not srv.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    thread.join(timeout=10)


def test_f10_tlx_tokens_are_redacted_in_the_access_log(server, access_log) -> None:
    token = "Zk3v9-secret-participant-token"
    _get(server + f"/tlx/{token}")
    _get(server + f"/api/tlx/{token}", method="POST")
    _get(server + f"/tlx/{token}?lang=en")
    _get(server + "/api/jobs")
    log = log_once_it_has(access_log, '"GET /api/jobs HTTP/1.1" 200')
    assert token not in log
    assert "/tlx/<redacted>" in log and "/api/tlx/<redacted>" in log
    assert '"GET /api/jobs HTTP/1.1" 200' in log


def test_f10_redact_path_leaves_other_paths_alone() -> None:
    assert redact_path("/tlx/abc?x=1") == "/tlx/<redacted>?x=1"
    assert redact_path("/participants/3/session") == "/participants/3/session"
    assert redact_path("/static/tlx/x.js") == "/static/tlx/x.js"


def test_f10_database_and_wal_are_created_0600(client: TestClient, settings) -> None:
    db = Path(settings.data_dir) / "gelloforce.sqlite3"
    client.get("/login")  # the app has written through the engine: the WAL exists
    for path in (db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")):
        if path.exists():
            assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert db.with_name(db.name + "-wal").exists()


def test_f10_an_existing_world_readable_database_is_tightened(tmp_path: Path) -> None:
    from gelloforce.studies.db import make_engine

    path = tmp_path / "old.sqlite3"
    path.write_bytes(b"")
    path.chmod(0o644)
    make_engine(f"sqlite:///{path}").dispose()
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
