"""The access log drops the pages' successful health polls and keeps everything else.

A real uvicorn server with the log config `gelloforce serve` uses, on loopback.
"""

from __future__ import annotations

import threading
import time
import urllib.error
import urllib.request

import pytest
import uvicorn
from fastapi import FastAPI, HTTPException

from gelloforce.app.web.access_log import uvicorn_log_config
from tests.waiting import wait_for


def _app() -> FastAPI:
    app = FastAPI()
    failing = {"on": False}

    @app.get("/api/control/health")
    def health() -> dict[str, str]:
        if failing["on"]:
            raise HTTPException(status_code=503, detail="rig down")
        return {"state": "running"}

    @app.get("/api/jobs")
    def jobs() -> list[str]:
        return []

    @app.post("/api/fail")
    def fail() -> None:
        failing["on"] = True

    return app


def _get(url: str, method: str = "GET") -> int:
    request = urllib.request.Request(url, method=method)
    try:
        with urllib.request.urlopen(request, timeout=5) as resp:
            return resp.status
    except urllib.error.HTTPError as exc:
        return exc.code


@pytest.fixture
def access_log(tmp_path):
    return tmp_path / "access.log"


@pytest.fixture
def server(access_log):
    from tests.app.browser_support import free_port

    port = free_port()
    log_config = uvicorn_log_config()
    # The same handler (formatter, filters), writing to a file instead of stdout.
    handler = log_config["handlers"]["access"]
    handler.pop("stream")
    handler.update({"class": "logging.FileHandler", "filename": str(access_log)})
    config = uvicorn.Config(
        _app(), host="127.0.0.1", port=port, log_config=log_config, log_level="info"
    )
    srv = uvicorn.Server(config)
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not srv.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    thread.join(timeout=10)


def log_once_it_has(access_log, line: str, timeout_s: float = 10.0) -> str:
    """The access log's text once it contains ``line``: uvicorn writes a request's line
    after sending its response, so a test that reads the log right away can miss it."""
    wait_for(lambda: line in access_log.read_text(), timeout_s, f"{line!r} in the access log")
    return access_log.read_text()


def test_successful_polls_are_dropped_failures_and_other_requests_kept(server, access_log):
    for _ in range(5):
        assert _get(server + "/api/control/health") == 200
    assert _get(server + "/api/control/health?verbose=1") == 200
    assert _get(server + "/api/jobs") == 200
    assert _get(server + "/api/fail", method="POST") == 200
    assert _get(server + "/api/control/health") == 503
    # The access line is written after the response: wait for the last request's.
    log = log_once_it_has(access_log, '"GET /api/control/health HTTP/1.1" 503')
    assert '"GET /api/jobs HTTP/1.1" 200' in log
    assert '"POST /api/fail HTTP/1.1" 200' in log
    assert '"GET /api/control/health HTTP/1.1" 503' in log  # a failing poll is news
    assert '/api/control/health HTTP/1.1" 200' not in log
    assert "health?verbose=1" not in log
