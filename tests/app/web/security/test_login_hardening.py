"""Issue 12, F8: login throttling, no user-name oracle by timing, logout revokes the session."""

from __future__ import annotations

import hashlib

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web.security.sessions import LoginThrottle
from tests.app.conftest import ADMIN_PASSWORD, login, page_csrf

SESSION_COOKIE = "gelloforce_session"


def _try(client: TestClient, username: str, password: str):
    token = page_csrf(client)
    return client.post(
        "/login",
        data={"username": username, "password": password, "csrf_token": token, "next": "/"},
        follow_redirects=False,
    )


def test_f8_login_is_throttled_per_user_even_for_the_right_password(client: TestClient) -> None:
    codes = [_try(client, "admin", f"wrong-{i}").status_code for i in range(8)]
    assert codes[:5] == [401] * 5 and set(codes[5:]) == {429}
    right = _try(client, "admin", ADMIN_PASSWORD)
    assert right.status_code == 429 and "too many failed logins" in right.text
    assert int(right.headers["Retry-After"]) > 0
    assert client.get("/api/users/me").status_code == 401


def test_f8_login_is_throttled_per_address_across_user_names(client: TestClient) -> None:
    codes = [_try(client, f"user{i}", "guess-guess").status_code for i in range(25)]
    assert codes.count(401) == 20 and codes[20:] == [429] * 5


def test_f8_throttle_window_slides() -> None:
    now = [0.0]
    throttle = LoginThrottle(max_per_user=2, max_per_address=100, window_s=10, clock=lambda: now[0])
    throttle.failed("a", "1.2.3.4")
    throttle.failed("a", "1.2.3.4")
    assert throttle.retry_after_s("a", "1.2.3.4") == pytest.approx(10)
    assert throttle.retry_after_s("b", "1.2.3.4") == 0
    now[0] = 10.5
    assert throttle.retry_after_s("a", "1.2.3.4") == 0


def test_f8_unknown_user_costs_one_scrypt_like_a_known_one(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    _try(client, "nobody", "warm-up-the-dummy")  # the dummy hash is made once, lazily
    calls: list[int] = []
    real = hashlib.scrypt

    def counting(*args, **kwargs):
        calls.append(kwargs.get("n", 0))
        return real(*args, **kwargs)

    monkeypatch.setattr(hashlib, "scrypt", counting)
    assert _try(client, "nobody-here", "some-password").status_code == 401
    unknown = list(calls)
    calls.clear()
    assert _try(client, "admin", "some-password").status_code == 401
    assert unknown == calls and len(calls) == 1


def test_f8_logout_revokes_a_copied_session_cookie(client: TestClient) -> None:
    csrf = login(client)
    copied = client.cookies.get(SESSION_COOKIE)
    assert client.get("/api/users/me").status_code == 200
    resp = client.post("/logout", data={"csrf_token": csrf}, follow_redirects=False)
    assert resp.status_code == 303
    with TestClient(client.app) as thief:
        thief.cookies.set(SESSION_COOKIE, copied)
        assert thief.get("/api/users/me").status_code == 401
        assert thief.get("/", follow_redirects=False).status_code == 303


def test_f8_session_rows_are_hashed_and_deleted(client: TestClient) -> None:
    from sqlalchemy import select

    from gelloforce.app.web.models import WebSession

    csrf = login(client)
    sessions = client.app.state.gf.sessions
    with sessions() as db:
        rows = list(db.scalars(select(WebSession)))
    assert len(rows) == 1 and len(rows[0].id_hash) == 64
    raw_cookie = client.cookies.get(SESSION_COOKIE)
    assert rows[0].id_hash not in raw_cookie
    client.post("/logout", data={"csrf_token": csrf})
    with sessions() as db:
        assert list(db.scalars(select(WebSession))) == []
