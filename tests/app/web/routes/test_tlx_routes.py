"""The participant's TLX form from a one-time link (app/web/routes/pages/tlx.py, api/tlx.py)."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient

from tests.app.conftest import TLX_KEYS, study_body


def _link(client: TestClient) -> tuple[int, str]:
    sid = client.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    pid = client.post(
        f"/api/studies/{sid}/participants", json={"code": "P07", "consent": True}
    ).json()["id"]
    for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
        client.post(f"/api/participants/{pid}/actions/{action}", json={})
    client.post(f"/api/participants/{pid}/actions/outcome", json={"success": False})
    url = client.post(f"/api/participants/{pid}/actions/tlx_link", json={}).json()["tlx_url"]
    return pid, url.rsplit("/", 1)[1]


def test_form_shows_official_wording_and_no_numbers(authed: TestClient) -> None:
    _pid, token = _link(authed)
    with TestClient(authed.app) as phone:  # another device: no login, no cookie
        html = phone.get(f"/tlx/{token}").text
    for text in (
        "Mental Demand",
        "How mentally demanding was the task?",
        "Perfect",
        "Failure",
        "Very Low",
    ):
        assert text in html
    assert html.count('type="range" min="0" max="100" step="5"') == 6
    # Random tokens (the link's and the CSRF one) can spell anything: leave them
    # out before looking for the participant's code or the feedback law's name.
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', html).group(1)
    visible = html.replace(token, "").replace(csrf, "")
    assert (
        "P07" not in visible and "fp" not in visible.split("<main>")[1]
    )  # nothing about who or which law
    assert not re.search(r"<output|>\s*\d{1,3}\s*</", html.split("<main>")[1])


def test_form_submits_once_and_link_then_closes(authed: TestClient) -> None:
    pid, token = _link(authed)
    with TestClient(authed.app) as phone:
        csrf = re.search(
            r'name="csrf_token" value="([^"]+)"', phone.get(f"/tlx/{token}").text
        ).group(1)
        form = {k: "55" if k != "effort" else "20" for k in TLX_KEYS} | {"csrf_token": csrf}
        done = phone.post(f"/tlx/{token}", data=form)
        assert done.status_code == 200 and "answers were recorded" in done.text
        again = phone.post(f"/tlx/{token}", data=form)
        assert again.status_code == 410 and "already used" in again.text
        assert phone.get(f"/tlx/{token}").status_code == 410
    assert authed.get(f"/api/participants/{pid}").json()["next_step"]["kind"] == "practice"


def test_incomplete_or_off_grid_answers_are_refused_and_link_stays_usable(
    authed: TestClient,
) -> None:
    _pid, token = _link(authed)
    with TestClient(authed.app) as phone:
        csrf = re.search(
            r'name="csrf_token" value="([^"]+)"', phone.get(f"/tlx/{token}").text
        ).group(1)
        partial = {k: "50" for k in TLX_KEYS[:5]} | {"frustration": "", "csrf_token": csrf}
        resp = phone.post(f"/tlx/{token}", data=partial)
        assert resp.status_code == 422 and "frustration" in resp.text
        off_grid = phone.post(f"/api/tlx/{token}", json=dict.fromkeys(TLX_KEYS, 52))
        assert off_grid.status_code == 422
        ok = phone.post(f"/api/tlx/{token}", json=dict.fromkeys(TLX_KEYS, 50))
        assert ok.status_code == 201


def test_form_post_without_csrf_is_refused(authed: TestClient) -> None:
    _pid, token = _link(authed)
    with TestClient(authed.app) as phone:
        phone.get(f"/tlx/{token}")
        resp = phone.post(f"/tlx/{token}", data=dict.fromkeys(TLX_KEYS, "50"))
        assert resp.status_code == 403


def test_unknown_link_reaches_nothing(client: TestClient) -> None:
    assert client.get("/tlx/not-a-token").status_code == 410
    resp = client.post("/api/tlx/not-a-token", json=dict.fromkeys(TLX_KEYS, 50))
    assert resp.status_code == 410 and "unknown link" in resp.json()["detail"]
