"""The operator view in headless Chromium against the simulated rig, with Viser embedded."""

from __future__ import annotations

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
        assert re.match(r"http://127\.0\.0\.1:\d+$", src)
        assert page.request.get(src).status == 200  # Viser serves its own client
        page.wait_for_function("document.querySelector('#ws-state').textContent.includes('live')")
        assert re.search(r"\d+(\.\d+)? Hz", page.locator("#rate").inner_text())

        # The badge says whether the arm follows GELLO, not only that the process runs.
        page.click('[data-cmd="engage"]')
        page.wait_for_function("document.querySelector('#rig-state').textContent === 'engaged'")
        page.select_option("#controller", "fp_jacobian")
        assert _result(page, "").strip() == "controller: ok"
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
        page.click("#episodes tbody button")
        replay = _result(page, last)
        assert replay.startswith("episodes/replay") and ": ok" in replay
        page.click('[data-cmd="estop"]')
        page.wait_for_function(
            "document.querySelector('#cmd-result').textContent.startsWith('estop')"
        )
        deadline = time.monotonic() + 10  # health is the supervisor's 0.5 s status poll
        while not page.request.get("/api/control/health").json()["status"]["estop"]:
            assert time.monotonic() < deadline, "e-stop never showed in the health"
            time.sleep(0.2)
        page.wait_for_function("document.querySelector('#rig-state').textContent === 'e-stop'")
