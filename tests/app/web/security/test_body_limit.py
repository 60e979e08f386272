"""Issue 28 item 8: every request body has a size limit, a small one where no login is
needed (app/web/body_limit.py). Before, an unauthenticated 200 MiB JSON body to
``/api/tlx/...`` was read in full before its 422."""

from __future__ import annotations

import json

from fastapi.testclient import TestClient

from gelloforce.app.web.body_limit import LIMIT_BYTES, PUBLIC_LIMIT_BYTES


def test_a_large_body_without_login_is_refused_before_it_is_read(client: TestClient) -> None:
    big = json.dumps({"mental": "x" * (PUBLIC_LIMIT_BYTES + 1)})
    resp = client.post("/api/tlx/xxxx", content=big, headers={"content-type": "application/json"})
    assert resp.status_code == 413, resp.text
    assert "at most 16 KiB" in resp.json()["detail"]

    # Streamed without a Content-Length: counted as it arrives and cut at the limit.
    def chunks():
        for _ in range(100):
            yield b" " * 8192

    resp = client.post(
        "/api/tlx/xxxx", content=chunks(), headers={"content-type": "application/json"}
    )
    assert resp.status_code == 413
    # A normal form still goes through to the route (an unknown link: 410).
    assert client.post("/api/tlx/xxxx", json=dict.fromkeys(("mental",), 50)).status_code in (
        404,
        410,
        422,
    )


def test_a_logged_in_route_takes_forms_and_refuses_megabytes(authed: TestClient) -> None:
    from tests.app.conftest import study_body

    body = study_body(protocol="p" * 19_000)  # a long protocol text is fine
    assert authed.post("/api/studies", json=body).status_code == 201
    huge = study_body(name="huge", notes="n" * (LIMIT_BYTES + 1))
    resp = authed.post("/api/studies", json=huge)
    assert resp.status_code == 413 and "at most 1024 KiB" in resp.json()["detail"]
    assert [s["name"] for s in authed.get("/api/studies").json()] == [body["name"]]


def test_every_answer_carries_the_security_headers(client: TestClient) -> None:
    """Issue 28 item 10: no framing by other sites, no sniffing, no token in a Referer."""
    for resp in (
        client.get("/login"),
        client.get("/api/studies"),  # 401
        client.post("/api/tlx/x", content=b" " * 20_000, headers={"content-type": "text/plain"}),
    ):
        assert resp.headers["x-content-type-options"] == "nosniff", resp.status_code
        assert resp.headers["x-frame-options"] == "SAMEORIGIN"
        assert "frame-ancestors 'self'" in resp.headers["content-security-policy"]
        assert resp.headers["referrer-policy"] == "same-origin"


def test_a_foreign_origin_cannot_open_the_telemetry_websocket(authed: TestClient) -> None:
    """Issue 28 item 10: a page of another site, with the operator's cookie, is refused;
    the app's own page is not."""
    import pytest
    from starlette.websockets import WebSocketDisconnect

    with (
        pytest.raises(WebSocketDisconnect) as refused,
        authed.websocket_connect(
            "/ws/telemetry", headers={"origin": "http://evil.example", "host": "testserver"}
        ) as ws,
    ):
        ws.receive_json()
    assert refused.value.code == 1008 and "cross-origin" in refused.value.reason
    with authed.websocket_connect(
        "/ws/telemetry", headers={"origin": "http://testserver", "host": "testserver"}
    ):
        pass  # accepted: the app's own origin


def test_links_in_the_episodes_folder_are_not_listed(
    authed: TestClient, settings, tmp_path
) -> None:
    """Issue 28 item 10: a symlink (to a file or a folder outside) is not followed."""
    from gelloforce.episode.synthetic import write_synthetic_episode

    outside = tmp_path / "outside"
    target = write_synthetic_episode(outside, 0, num_steps=5)
    inside = settings.episodes_dir / "operator"
    write_synthetic_episode(inside, 1, num_steps=5)
    (inside / "linked.hdf5").symlink_to(target)
    (settings.episodes_dir / "elsewhere").symlink_to(outside, target_is_directory=True)
    names = [e["name"] for e in authed.get("/api/control/episodes").json()]
    assert names == ["operator/episode_1.hdf5"]
