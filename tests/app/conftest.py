"""Fixtures for the web app tests: the real app on a fresh SQLite file, logged-in clients."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web import Settings, create_app

ADMIN_PASSWORD = "correct-horse-battery"
TLX_KEYS = ("mental", "physical", "temporal", "performance", "effort", "frustration")


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    """No rig and no Viser: the console, TLX, results and jobs work without them."""
    return Settings(
        data_dir=tmp_path / "data",
        start_control=False,
        viser_port=0,
        admin_password=ADMIN_PASSWORD,
        job_cancel_grace_s=1.0,
    )


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


def page_csrf(client: TestClient, path: str = "/login") -> str:
    html = client.get(path).text
    match = re.search(r'name="csrf_token" value="([^"]+)"', html) or re.search(
        r'name="csrf-token" content="([^"]+)"', html
    )
    assert match, f"no CSRF token on {path}"
    return match.group(1)


def login(client: TestClient, username: str = "admin", password: str = ADMIN_PASSWORD) -> str:
    """Log in through the form; returns the session's CSRF token for JSON calls."""
    token = page_csrf(client)
    resp = client.post(
        "/login",
        data={"username": username, "password": password, "csrf_token": token, "next": "/"},
        follow_redirects=False,
    )
    assert resp.status_code == 303, resp.text
    return page_csrf(client, "/")


@pytest.fixture
def authed(client: TestClient) -> TestClient:
    """A logged-in client whose JSON writes carry the CSRF header."""
    csrf = login(client)
    client.headers["X-CSRF-Token"] = csrf
    return client


def study_body(name: str = "Pilot", **overrides: object) -> dict:
    body = {
        "name": name,
        "task": "nut_assembly",
        "practice_duration_s": 120,
        "condition_a": {"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.0},
        "condition_b": {"blind_label": "Controller B", "feedback_law": "fp", "k_f": 0.1},
    }
    body.update(overrides)
    return body


def run_session(
    client: TestClient, participant_id: int, ratings: dict[int, dict[str, int]]
) -> list[str]:
    """Drive one participant through the whole guided sequence via the API.

    ``ratings`` maps period (1, 2) to the six TLX ratings submitted from the link.
    Returns the step kinds seen, in order.
    """
    seen = []
    while True:
        step = client.get(f"/api/participants/{participant_id}").json()["next_step"]
        seen.append(step["kind"])
        kind = step["kind"]
        if kind == "done":
            return seen
        action, body = {
            "consent": ("consent", {}),
            "practice": ("end_practice" if step["in_progress"] else "start_practice", {}),
            "trial": ("end_trial" if step["in_progress"] else "start_trial", {}),
            "outcome": ("outcome", {"success": True, "notes": "ok"}),
            "tlx": ("tlx_link", {}),
            "feedback": ("feedback", {"feedback": "fine"}),
        }[kind]
        if action == "start_trial":  # a measured trial needs the rig engaged
            engage = client.post(f"/api/participants/{participant_id}/actions/engage", json={})
            assert engage.status_code == 200, engage.text
        resp = client.post(f"/api/participants/{participant_id}/actions/{action}", json=body)
        assert resp.status_code == 200, resp.text
        if kind == "tlx":
            token = resp.json()["tlx_url"].rsplit("/", 1)[1]
            answer = client.post(f"/api/tlx/{token}", json=ratings[step["period"]])
            assert answer.status_code == 201, answer.text
