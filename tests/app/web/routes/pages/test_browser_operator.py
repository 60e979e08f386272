"""The operator view in headless Chromium against the simulated rig, with Viser embedded."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, operator_page, serve, wait_recorded_steps

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]
PASSWORD = "operator-test-pass"


def _text(page) -> str:
    return page.evaluate("document.querySelector('#cmd-result').textContent")


def _result(page, previous: str) -> str:
    """Wait for the command result line to change from ``previous`` (raw textContent)."""
    page.wait_for_function(
        "prev => document.querySelector('#cmd-result').textContent !== prev", arg=previous
    )
    return _text(page)


def test_operator_controls_plots_recording_and_replay(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with (
        serve(tmp_path / "data", PASSWORD, control=True, viser=True) as base,
        sync_playwright() as pw,
        operator_page(pw, tmp_path / "profile", base, PASSWORD) as page,
    ):
        src = page.locator("#viser").get_attribute("src")
        # Viser's own page, told to open its websocket with this login's pass in it.
        assert re.match(r"http://127\.0\.0\.1:\d+/\?websocket=ws%3A%2F%2F.+%2Fpass%2F", src)
        assert page.request.get(src).status == 200  # Viser serves its own client
        viser_frames: list[str] = []
        page.on(
            "websocket",
            lambda ws: (
                "/pass/" in ws.url and ws.on("framereceived", lambda _: viser_frames.append(ws.url))
            ),
        )
        page.reload()  # the iframe's websocket again, now watched: admitted, the scene arrives
        deadline = time.monotonic() + 30
        while len(viser_frames) < 5:
            assert time.monotonic() < deadline, "the 3D view's websocket got no scene"
            page.wait_for_timeout(100)
        page.wait_for_function("document.querySelector('#ws-state').textContent.includes('live')")
        assert re.search(r"\d+(\.\d+)? Hz", page.locator("#rate").inner_text())

        # The badge says whether the arm follows GELLO, not only that the process runs.
        page.click('[data-cmd="engage"]')
        assert _result(page, "").strip() == "engage: ok"
        # (A loop slowed by a busy machine says "slow loop" there instead, more urgent;
        # the Engaged field says it either way.)
        page.wait_for_function(
            "document.querySelector('#engaged').textContent === 'true' && ['engaged', "
            "'slow loop'].includes(document.querySelector('#rig-state').textContent)"
        )
        page.select_option("#controller", "fp_jacobian")
        assert _result(page, "engage: ok ").strip() == "controller: ok"
        deadline = time.monotonic() + 10
        while (
            page.request.get("/api/control/health").json()["status"]["controller"] != "fp_jacobian"
        ):
            assert time.monotonic() < deadline
            time.sleep(0.2)
        too_big = page.request.post(
            "/api/control/kf",
            data={"k_f": 50.0},
            headers={
                "X-CSRF-Token": page.locator('meta[name="csrf-token"]').get_attribute("content")
            },
        )
        assert too_big.status == 422  # beyond K_F_LIMITS' hard maximum: refused by the API

        last = _text(page)
        page.click('[data-cmd="episode/start"]')
        last = _result(page, last)
        assert last.startswith("episode/start: ok")
        wait_recorded_steps(page, 50)  # 1 s at 50 Hz
        page.click('[data-cmd="episode/stop"][data-body*="true"]')
        last = _result(page, last)
        assert last.startswith("episode/stop: ok") and ".hdf5" in last
        page.wait_for_selector("#episodes tbody button")
        # In slow motion (0.1x: the 1 s episode plays for 10 s), time to see it and stop it.
        page.select_option("#replay-speed", "0.1")
        page.click("#episodes tbody button")
        replay = _result(page, last)
        assert re.match(r"replay operator/episode_\d+\.hdf5: ok", replay), replay  # not URL-encoded
        # Issue 30 item 12: the replay shows its progress and a Stop; meanwhile Record and a
        # second replay are refused, by the page and by the API.
        page.wait_for_selector("#replay-box:not([hidden])")
        first = float(page.locator("#replay-progress").get_attribute("value") or 0)
        page.wait_for_function(
            "v => parseFloat(document.querySelector('#replay-progress').value) > v", arg=first
        )
        assert "episode_" in page.locator("#replay-name").inner_text()
        assert re.search(r"of \d+, 0\.1×\)", page.locator("#replay-time").inner_text())
        assert page.locator('[data-cmd="episode/start"]').is_disabled()
        assert page.locator("#episodes tbody button").first.is_disabled()
        csrf = {"X-CSRF-Token": page.locator('meta[name="csrf-token"]').get_attribute("content")}
        refused = page.request.post("/api/control/episode/start", data={}, headers=csrf)
        assert refused.status == 409 and "replaying" in refused.json()["detail"]
        name = page.request.get("/api/control/episodes").json()[0]["name"]
        again = page.request.post(f"/api/control/episodes/replay?name={name}", headers=csrf)
        assert again.status == 409 and "stop that replay first" in again.json()["detail"]
        if shots := os.environ.get("GELLOFORCE_SCREENSHOTS"):
            page.screenshot(path=str(Path(shots) / "operator_replay.png"), full_page=True)
        page.click("#replay-stop")
        page.wait_for_selector("#replay-box", state="hidden")
        assert not page.request.get("/api/control/episodes/replay").json()["reply"]["playing"]
        page.wait_for_function("!document.querySelector('[data-cmd=\"episode/start\"]').disabled")
        last = _text(page)
        page.click('[data-cmd="estop"]')
        page.wait_for_function(
            "document.querySelector('#cmd-result').textContent.startsWith('estop')"
        )
        deadline = time.monotonic() + 10  # health is the supervisor's 0.5 s status poll
        while not page.request.get("/api/control/health").json()["status"]["estop"]:
            assert time.monotonic() < deadline, "e-stop never showed in the health"
            time.sleep(0.2)
        page.wait_for_function("document.querySelector('#rig-state').textContent === 'e-stop'")
