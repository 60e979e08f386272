"""Issue 28 item 3: a stolen cookie must not become a permanent credential. Before, the
cookie's CSRF token was enough to mint ``gf_...`` tokens that never expired, could not be
listed or revoked, and outlived the victim's logout."""

from __future__ import annotations

from datetime import timedelta

from fastapi.testclient import TestClient

from tests.app.conftest import ADMIN_PASSWORD, login


def _mint(client: TestClient, csrf: str, **body: object):
    return client.post("/api/tokens", json=body, headers={"X-CSRF-Token": csrf})


def test_a_token_needs_the_password_and_dies_with_the_session_that_made_it(
    client: TestClient,
) -> None:
    csrf = login(client)
    # The attacker holds the cookie (and its CSRF token), not the password.
    stolen = _mint(client, csrf, name="attacker", password="guess")
    assert stolen.status_code == 401 and "password" in stolen.json()["detail"]
    assert _mint(client, csrf, name="attacker").status_code == 422  # no password at all

    made = _mint(
        client, csrf, name="script", password=ADMIN_PASSWORD, ttl_days=2, scopes=["read", "control"]
    )
    assert made.status_code == 201, made.text
    token, token_id = made.json()["token"], made.json()["id"]
    bearer = {"Authorization": f"Bearer {token}"}
    with TestClient(client.app) as script:
        assert script.get("/api/users/me", headers=bearer).status_code == 200
        listed = script.get("/api/tokens", headers=bearer).json()
        assert [(t["id"], t["name"], t["active"]) for t in listed] == [(token_id, "script", True)]
        assert "token" not in listed[0]
        # The victim logs out: the cookie and the tokens its session made open nothing.
        client.post("/logout", data={"csrf_token": csrf})
        assert client.get("/api/users/me").status_code == 401
        assert script.get("/api/users/me", headers=bearer).status_code == 401
        assert script.post("/api/control/estop", headers=bearer).status_code == 401


def test_tokens_are_revoked_by_their_owner_and_expire(client: TestClient) -> None:
    from gelloforce.app.web.models import ApiToken, utcnow

    csrf = login(client)
    first = _mint(client, csrf, name="a", password=ADMIN_PASSWORD).json()
    second = _mint(client, csrf, name="b", password=ADMIN_PASSWORD).json()
    assert (
        29
        < (
            (
                __import__("datetime").datetime.fromisoformat(first["expires_at"]) - utcnow()
            ).total_seconds()
            / 86400
        )
        <= 30
    )  # 30 days by default
    revoked = client.delete(f"/api/tokens/{first['id']}", headers={"X-CSRF-Token": csrf})
    assert revoked.status_code == 200 and revoked.json()["revoked_at"] is not None
    with TestClient(client.app) as script:
        gone = {"Authorization": f"Bearer {first['token']}"}
        assert script.get("/api/users/me", headers=gone).status_code == 401
        live = {"Authorization": f"Bearer {second['token']}"}
        assert script.get("/api/users/me", headers=live).status_code == 200
        # Expired: moved past its time in the database (the clock the check reads).
        with client.app.state.gf.sessions() as db:
            row = db.get(ApiToken, second["id"])
            row.expires_at = utcnow() - timedelta(seconds=1)
            db.commit()
        assert script.get("/api/users/me", headers=live).status_code == 401
    states = {t["name"]: t["active"] for t in client.get("/api/tokens").json()}
    assert states == {"a": False, "b": False}
    assert client.delete("/api/tokens/999", headers={"X-CSRF-Token": csrf}).status_code == 404


def test_a_token_does_only_what_its_scopes_allow(client: TestClient) -> None:
    """Issue 28 item 3, scopes: a read-only token (the default) reads and writes nothing;
    a control token commands the rig but creates no study; no token submits a page's
    form; what the token may do is listed; an unknown scope is refused at minting."""
    from tests.app.conftest import study_body

    csrf = login(client)
    plain = _mint(client, csrf, name="reader", password=ADMIN_PASSWORD)
    assert plain.status_code == 201 and plain.json()["scopes"] == ["read"]
    rig = _mint(client, csrf, name="rig", password=ADMIN_PASSWORD, scopes=["control", "read"])
    assert rig.json()["scopes"] == ["read", "control"]
    bad = _mint(client, csrf, name="x", password=ADMIN_PASSWORD, scopes=["root"])
    assert bad.status_code == 422
    assert _mint(client, csrf, name="x", password=ADMIN_PASSWORD, scopes=[]).status_code == 422

    reader = {"Authorization": f"Bearer {plain.json()['token']}"}
    controller = {"Authorization": f"Bearer {rig.json()['token']}"}
    with TestClient(client.app) as script:
        assert script.get("/api/users/me", headers=reader).status_code == 200
        assert script.get("/api/studies", headers=reader).status_code == 200
        refused = script.post("/api/control/estop", headers=reader)
        assert refused.status_code == 403
        assert "needs 'control'" in refused.json()["detail"], refused.json()
        assert script.post("/api/studies", json=study_body(), headers=reader).status_code == 403
        # The control token reaches the rig (offline here: 503, not a refusal of the token).
        assert script.post("/api/control/estop", headers=controller).status_code != 403
        no_study = script.post("/api/studies", json=study_body(), headers=controller)
        assert no_study.status_code == 403 and "needs 'studies'" in no_study.json()["detail"]
        # Minting or revoking with a token needs the 'tokens' scope.
        assert (
            script.delete(f"/api/tokens/{plain.json()['id']}", headers=controller).status_code
            == 403
        )
        # A page's form is the browser session's, never a token's.
        form = script.post("/jobs", data={"kind": "train"}, headers=controller)
        assert form.status_code == 403 and "cannot POST /jobs" in form.text, form.text[-600:]
    listed = {t["name"]: t["scopes"] for t in client.get("/api/tokens").json()}
    assert listed == {"reader": ["read"], "rig": ["read", "control"]}
