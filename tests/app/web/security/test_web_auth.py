"""Login, session cookie, CSRF and bearer tokens (app/web/deps.py, routes/pages/auth.py)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from tests.app.conftest import ADMIN_PASSWORD, login, page_csrf, study_body


def test_pages_and_api_need_login(client: TestClient) -> None:
    page = client.get("/studies", follow_redirects=False)
    assert page.status_code == 303 and page.headers["location"] == "/login?next=/studies"
    api = client.get("/api/studies")
    assert api.status_code == 401 and "login required" in api.json()["detail"]


def test_wrong_password_is_refused(client: TestClient) -> None:
    token = page_csrf(client)
    resp = client.post(
        "/login", data={"username": "admin", "password": "nope", "csrf_token": token}
    )
    assert resp.status_code == 401 and "wrong username or password" in resp.text
    assert client.get("/api/users/me").status_code == 401


def test_login_sets_a_signed_httponly_lax_cookie(client: TestClient) -> None:
    token = page_csrf(client)
    resp = client.post(
        "/login",
        data={
            "username": "admin",
            "password": ADMIN_PASSWORD,
            "csrf_token": token,
            "next": "/jobs",
        },
        follow_redirects=False,
    )
    assert resp.status_code == 303 and resp.headers["location"] == "/jobs"
    cookie = resp.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=lax" in cookie
    assert client.get("/api/users/me").json()["username"] == "admin"


def test_login_form_without_csrf_token_is_refused(client: TestClient) -> None:
    client.get("/login")
    resp = client.post("/login", data={"username": "admin", "password": ADMIN_PASSWORD})
    assert resp.status_code == 403


def test_open_redirect_after_login_is_prevented(client: TestClient) -> None:
    token = page_csrf(client)
    resp = client.post(
        "/login",
        data={
            "username": "admin",
            "password": ADMIN_PASSWORD,
            "csrf_token": token,
            "next": "//evil.example",
        },
        follow_redirects=False,
    )
    assert resp.headers["location"] == "/"


def test_cookie_writes_need_the_csrf_token(client: TestClient) -> None:
    csrf = login(client)
    refused = client.post("/api/studies", json=study_body())
    assert refused.status_code == 403 and "CSRF" in refused.json()["detail"]
    accepted = client.post("/api/studies", json=study_body(), headers={"X-CSRF-Token": csrf})
    assert accepted.status_code == 201


def test_bearer_token_works_without_cookie_or_csrf(client: TestClient, settings) -> None:
    csrf = login(client)
    token = client.post(
        "/api/tokens",
        json={"name": "script", "password": ADMIN_PASSWORD, "scopes": ["read", "studies"]},
        headers={"X-CSRF-Token": csrf},
    ).json()["token"]
    with TestClient(client.app) as script:
        headers = {"Authorization": f"Bearer {token}"}
        assert script.get("/api/users/me", headers=headers).json()["username"] == "admin"
        assert (
            script.post("/api/studies", json=study_body("ByToken"), headers=headers).status_code
            == 201
        )
        assert (
            script.get("/api/users/me", headers={"Authorization": "Bearer gf_wrong"}).status_code
            == 401
        )


def test_logout_ends_the_session(client: TestClient) -> None:
    csrf = login(client)
    resp = client.post("/logout", data={"csrf_token": csrf}, follow_redirects=False)
    assert resp.status_code == 303
    assert client.get("/api/users/me").status_code == 401


def test_first_run_prints_a_generated_password_once(tmp_path, capsys) -> None:
    from gelloforce.app.web import Settings, create_app

    settings = Settings(data_dir=tmp_path / "d", start_control=False, viser_port=0)
    with TestClient(create_app(settings)):
        pass
    out = capsys.readouterr().out
    assert "created experimenter account 'admin' with password" in out
    password = out.split("with password '")[1].split("'")[0]
    with TestClient(create_app(settings)) as c:  # second start: no new account, no print
        assert "created experimenter account" not in capsys.readouterr().out
        login(c, "admin", password)
        assert c.get("/api/users/me").status_code == 200


def test_telemetry_websocket_needs_login(client: TestClient) -> None:
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as err, client.websocket_connect("/ws/telemetry") as ws:
        ws.receive_json()
    assert err.value.code == 1008
