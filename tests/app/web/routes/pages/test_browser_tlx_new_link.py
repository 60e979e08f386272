"""Issue 30 item 7 in headless Chromium: after "New link" on the session page, the
participant's phone (another browser, no cookies) opening the old link is told it was
replaced before filling anything in, and the new link opens the form. ``gelloforce
serve`` runs as a subprocess."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, CHROMIUM_ARGS, log_in, serve
from tests.app.conftest import study_body

pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(300),
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "tlx-new-link-pass"


def test_an_old_link_is_refused_on_the_phone_after_new_link(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with serve(tmp_path / "data", PASSWORD, control=False) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            console = browser.new_context(base_url=base).new_page()
            console.set_default_timeout(30_000)
            console.goto("/studies")
            log_in(console, PASSWORD, r"/studies$")
            csrf = {
                "X-CSRF-Token": console.locator('meta[name="csrf-token"]').get_attribute("content")
            }
            api = console.request
            sid = api.post("/api/studies", data=study_body(practice_duration_s=0), headers=csrf)
            sid = sid.json()["id"]
            pid = api.post(
                f"/api/studies/{sid}/participants",
                data={"code": "P01", "consent": True},
                headers=csrf,
            ).json()["id"]
            for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
                done = api.post(f"/api/participants/{pid}/actions/{action}", data={}, headers=csrf)
                assert done.ok, done.text()
            api.post(
                f"/api/participants/{pid}/actions/outcome", data={"success": True}, headers=csrf
            )
            console.goto(f"/participants/{pid}/session")
            console.click('button[data-action="tlx_link"]')
            old = console.locator("#tlx-link").get_attribute("href")
            console.click('button[data-action="tlx_link"]')  # "New link"
            console.wait_for_function(
                "old => document.querySelector('#tlx-link').getAttribute('href') !== old", arg=old
            )
            new = console.locator("#tlx-link").get_attribute("href")

            phone = browser.new_context(viewport={"width": 390, "height": 844}).new_page()
            phone.goto(old)
            assert "replaced by a newer one" in phone.locator("main").inner_text()
            assert phone.locator('input[name="mental"]').count() == 0
            phone.goto(new)
            assert phone.locator('input[name="mental"]').count() == 1
        finally:
            browser.close()
