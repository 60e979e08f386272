"""Issue 28, second round: forwarded headers, tokens in the error log, a 500's connection.

The forwarded-header test runs the app under a real uvicorn server with the options
``gelloforce serve`` uses (``app/commands/serve.py:uvicorn_options``), because it is
uvicorn, not the app, that decides whose ``X-Forwarded-For`` to believe.
"""

from __future__ import annotations

import logging
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient

from gelloforce.app.commands.serve import uvicorn_options
from gelloforce.app.web import Settings, create_app
from tests.app.conftest import ADMIN_PASSWORD
from tests.waiting import wait_for


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def _uvicorn(settings: Settings) -> Iterator[int]:
    """The app under a real uvicorn server with ``serve``'s options; yields its port."""
    settings = settings.model_copy(update={"port": _free_port()})
    options = uvicorn_options(settings)
    options["log_config"] = None  # the test's own logging
    server = uvicorn.Server(uvicorn.Config(create_app(settings), **options))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, 30.0, "uvicorn started")
        yield settings.port
    finally:
        server.should_exit = True
        thread.join(timeout=30)


@pytest.fixture
def served(settings: Settings) -> Iterator[str]:
    with _uvicorn(settings) as port:
        yield f"http://127.0.0.1:{port}"


def _failed_login(http: httpx.Client, user: str, forwarded_for: str) -> int:
    page = http.get("/login").text
    token = re.search(r'name="csrf_token" value="([^"]+)"', page)
    assert token
    return http.post(
        "/login",
        data={"username": user, "password": "guess-guess", "csrf_token": token.group(1)},
        headers={"X-Forwarded-For": forwarded_for},
        follow_redirects=False,
    ).status_code


def test_a_forwarded_for_header_does_not_escape_the_login_throttle(served: str) -> None:
    with httpx.Client(base_url=served, timeout=30) as http:
        codes = [_failed_login(http, f"user{i}", "198.51.100.7") for i in range(21)]
        assert codes[:20] == [401] * 20 and codes[20] == 429
        # Another claimed address from the same socket is still the same client.
        assert _failed_login(http, "user99", "198.51.100.8") == 429


def test_forwarded_headers_are_believed_only_from_configured_proxies(settings: Settings) -> None:
    assert uvicorn_options(settings)["proxy_headers"] is False
    behind = settings.model_copy(update={"trusted_proxies": "10.0.0.5"})
    options = uvicorn_options(behind)
    assert options["proxy_headers"] is True and options["forwarded_allow_ips"] == "10.0.0.5"


@pytest.fixture(params=["bug", "disk full"])
def failing_tlx(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    import gelloforce.studies as studies

    def broken(*args: object, **kwargs: object) -> None:
        if request.param == "bug":
            raise RuntimeError("a bug")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(studies, "resolve_tlx_token", broken)
    return str(request.param)


def test_a_500_keeps_the_token_out_of_the_log_and_closes_the_connection(
    failing_tlx: str, settings: Settings, caplog: pytest.LogCaptureFixture
) -> None:
    """A bug: 500 with Connection: close. A full disk: 507 saying so (docs/security.md).
    Either way the log line has the path without the participant's token."""
    token = "live-token-0123456789abcdef"
    app = create_app(settings)
    with TestClient(app, raise_server_exceptions=False) as client, caplog.at_level(logging.ERROR):
        reply = client.get(f"/tlx/{token}")
    logged = "\n".join(r.getMessage() for r in caplog.records)
    if failing_tlx == "bug":
        assert reply.status_code == 500 and reply.headers["connection"] == "close"
        assert "unhandled error on GET /tlx/<redacted>" in logged
    else:
        assert reply.status_code == 507 and "the data disk is full" in reply.text
        assert "disk full on GET /tlx/<redacted>" in logged
    assert token not in logged and token not in caplog.text
    assert ADMIN_PASSWORD not in caplog.text


def test_a_200_mib_body_is_refused_at_its_headers_under_uvicorn(served: str) -> None:
    """Issue 28 item 8, as the attacker did it: the headers announce 200 MiB to a route
    without login; the answer (413) comes without a byte of the body sent, so nothing
    was read or held in memory."""
    import socket
    from urllib.parse import urlsplit

    host = urlsplit(served)
    with socket.create_connection((host.hostname, host.port), timeout=10) as sock:
        sock.sendall(
            b"POST /api/tlx/xxxx HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            b"Content-Type: application/json\r\nContent-Length: 209715200\r\n\r\n"
        )
        answer = sock.recv(4096).decode(errors="replace")
    assert answer.startswith("HTTP/1.1 413"), answer[:200]
    assert "at most 16 KiB" in answer


@pytest.fixture
def served_with_header_timeout(settings: Settings) -> Iterator[str]:
    with _uvicorn(settings.model_copy(update={"header_timeout_s": 1.0})) as port:
        yield f"127.0.0.1:{port}"


def _closed_by_server(sock, deadline_s: float, dribble: bytes = b"") -> float | None:
    """Send ``dribble`` a byte at a time (0.2 s apart) until the server closes the socket;
    seconds until it did, or None if it held on past ``deadline_s``."""
    import time

    sock.settimeout(0.2)
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < deadline_s:
        try:
            if sock.recv(4096) == b"":
                return time.monotonic() - start
        except TimeoutError:
            pass
        except OSError:
            return time.monotonic() - start
        try:
            sock.sendall(dribble[i % len(dribble) : i % len(dribble) + 1] if dribble else b"")
        except OSError:
            return time.monotonic() - start
        i += 1
    return None


def test_a_client_that_dribbles_its_headers_is_closed(served_with_header_timeout: str) -> None:
    """Slowloris (issue 28): one header byte every 0.2 s kept a connection open for ever,
    since any byte resets uvicorn's keep-alive timer. With a 1 s header deadline the
    server closes it; a normal request on another connection is served meanwhile, and a
    kept-alive connection gets the same deadline for its next request."""
    import socket

    host, port = served_with_header_timeout.split(":")
    with socket.create_connection((host, int(port))) as slow:
        slow.sendall(b"GET /login HTTP/1.1\r\nHost: x\r\n")
        closed_after = _closed_by_server(slow, 20.0, dribble=b"X-Slow: aaaaaaaa\r\n")
    assert closed_after is not None, "the server kept a dribbling client for 20 s"
    assert closed_after >= 0.5  # not before the deadline's order of magnitude
    with httpx.Client(base_url=f"http://{served_with_header_timeout}", timeout=30) as http:
        assert http.get("/login").status_code == 200
    with socket.create_connection((host, int(port))) as kept:
        kept.sendall(b"GET /login HTTP/1.1\r\nHost: x\r\n\r\n")
        kept.settimeout(10)
        assert kept.recv(4096).startswith(b"HTTP/1.1 200")
        kept.sendall(b"GET /login HTTP/1.1\r\n")  # the next request, dribbled
        assert _closed_by_server(kept, 20.0, dribble=b"X-Slow: b\r\n") is not None
