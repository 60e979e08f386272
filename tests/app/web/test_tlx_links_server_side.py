"""Issue 12, F12: participant links live on the server; the cookie stays small for any study size."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient

from tests.app.conftest import study_body

SESSION_COOKIE = "gelloforce_session"
PARTICIPANTS = 64


def _to_tlx_step(client: TestClient, study_id: int, code: str) -> int:
    pid = client.post(
        f"/api/studies/{study_id}/participants", json={"code": code, "consent": True}
    ).json()["id"]
    for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
        assert client.post(f"/api/participants/{pid}/actions/{action}", json={}).status_code == 200
    client.post(f"/api/participants/{pid}/actions/outcome", json={"success": True})
    return pid


def test_f12_64_participants_each_page_shows_its_link_and_qr_and_cookie_stays_small(
    authed: TestClient,
) -> None:
    sid = authed.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    csrf = authed.headers["X-CSRF-Token"]
    links: dict[int, str] = {}
    for i in range(PARTICIPANTS):
        pid = _to_tlx_step(authed, sid, f"P{i:03d}")
        resp = authed.post(
            f"/participants/{pid}/session/tlx_link",
            data={"csrf_token": csrf},
            follow_redirects=False,
        )
        assert resp.status_code == 303, resp.text[:300]
        assert len(authed.cookies.get(SESSION_COOKIE, "")) < 1000
        page = authed.get(f"/participants/{pid}/session").text
        match = re.search(r'id="tlx-link" href="([^"]+)"', page)
        assert match, f"participant {i}: no link on the page"
        assert "<svg" in page.split('id="qr"', 1)[1][:200]
        links[pid] = match.group(1)
    assert len(set(links.values())) == PARTICIPANTS
    # Every earlier participant's page still shows its own link (nothing was evicted).
    for pid, url in links.items():
        assert url in authed.get(f"/participants/{pid}/session").text
    assert len(authed.cookies.get(SESSION_COOKIE, "")) < 1000


def test_f12_a_used_link_is_forgotten_when_the_step_moves_on(authed: TestClient) -> None:
    sid = authed.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    pid = _to_tlx_step(authed, sid, "P1")
    authed.post(
        f"/participants/{pid}/session/tlx_link", data={"csrf_token": authed.headers["X-CSRF-Token"]}
    )
    store = authed.app.state.gf.tlx_links
    assert len(store) == 1
    token = next(iter(store._links.values()))
    phone = TestClient(authed.app)  # another device; no second lifespan (it would rebuild state)
    html = phone.get(f"/tlx/{token}").text
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', html).group(1)
    form = dict.fromkeys(
        ("mental", "physical", "temporal", "performance", "effort", "frustration"), "50"
    )
    assert phone.post(f"/tlx/{token}", data=form | {"csrf_token": csrf}).status_code == 200
    authed.get(f"/participants/{pid}/session")  # the step moved on: its link is forgotten
    assert len(store) == 0


def test_a_link_to_this_computer_itself_says_a_phone_cannot_open_it(
    authed: TestClient, monkeypatch
) -> None:
    """Issue 30, item 6: a 127.0.0.1 link gets the hint that names --public-url."""
    sid = authed.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    csrf = authed.headers["X-CSRF-Token"]
    pids = [_to_tlx_step(authed, sid, code) for code in ("P1", "P2")]
    settings = authed.app.state.gf.settings
    monkeypatch.setattr(settings, "public_base_url", "http://192.168.1.20:8000")
    authed.post(f"/participants/{pids[0]}/session/tlx_link", data={"csrf_token": csrf})
    page = authed.get(f"/participants/{pids[0]}/session").text
    assert 'href="http://192.168.1.20:8000/tlx/' in page and 'id="local-link-hint"' not in page
    monkeypatch.setattr(settings, "public_base_url", "http://127.0.0.1:8000")
    authed.post(f"/participants/{pids[1]}/session/tlx_link", data={"csrf_token": csrf})
    page = authed.get(f"/participants/{pids[1]}/session").text
    assert 'href="http://127.0.0.1:8000/tlx/' in page
    hint = page.split('id="local-link-hint"', 1)[1].split("</p>", 1)[0]
    assert "phone cannot open" in hint and "--public-url" in hint


def test_an_old_link_opens_nothing_after_new_link(authed: TestClient) -> None:
    """Issue 30, item 7: after "New link" the earlier link's page says it was replaced
    (before the participant fills anything in), the new one opens the form, and once
    that is submitted neither opens a form."""
    sid = authed.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    pid = _to_tlx_step(authed, sid, "P1")
    csrf = authed.headers["X-CSRF-Token"]
    tokens = []
    for _ in range(2):
        authed.post(f"/participants/{pid}/session/tlx_link", data={"csrf_token": csrf})
        page = authed.get(f"/participants/{pid}/session").text
        tokens.append(re.search(r'id="tlx-link" href="[^"]*/tlx/([^"]+)"', page).group(1))
    old, new = tokens
    assert old != new
    phone = TestClient(authed.app)
    refused = phone.get(f"/tlx/{old}")
    assert refused.status_code == 410 and "replaced by a newer one" in refused.text
    assert 'name="mental"' not in refused.text
    html = phone.get(f"/tlx/{new}")
    assert html.status_code == 200 and 'name="mental"' in html.text
    form_csrf = re.search(r'name="csrf_token" value="([^"]+)"', html.text).group(1)
    form = dict.fromkeys(
        ("mental", "physical", "temporal", "performance", "effort", "frustration"), "50"
    )
    assert phone.post(f"/tlx/{new}", data=form | {"csrf_token": form_csrf}).status_code == 200
    # The old link is still refused, and posting it anyway stores nothing.
    late = phone.post(f"/tlx/{old}", data=form | {"csrf_token": form_csrf})
    assert late.status_code == 410
    assert phone.get(f"/tlx/{new}").status_code == 410
