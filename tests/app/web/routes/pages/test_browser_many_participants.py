"""Issue 12, F12 in a real browser: a 64-participant study, every session page shows its link and QR.

Chromium stops storing a cookie past about 4 KB; when each participant link was kept in
the session cookie, the 60th participant's page showed no link at all. The participants
are brought to their TLX step through the API (the same session), then every session
page is opened in headless Chromium, the link created with the page's button, and the
link and QR code checked — and checked again for all of them at the end.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, CHROMIUM_ARGS, log_in, serve

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "browser-test-pass"
PARTICIPANTS = 64
COOKIE = "gelloforce_session"


def test_f12_64_participant_study_every_page_shows_its_link_and_qr(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with serve(tmp_path / "data", PASSWORD, control=False) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(base_url=base)
            page = context.new_page()
            page.set_default_timeout(30_000)
            page.goto("/login")
            log_in(page, PASSWORD, r"/$|/studies$")
            csrf = page.locator('meta[name="csrf-token"]').get_attribute("content")
            api = {"headers": {"X-CSRF-Token": csrf}}
            study = {
                "name": "Many",
                "task": "nut_assembly",
                "practice_duration_s": 0,
                "condition_a": {"blind_label": "Controller A", "feedback_law": "none", "k_f": 0},
                "condition_b": {"blind_label": "Controller B", "feedback_law": "fp", "k_f": 0.02},
            }
            resp = page.request.post("/api/studies", data=study, **api)
            assert resp.status == 201, resp.text()
            sid = resp.json()["id"]
            pids = []
            for i in range(PARTICIPANTS):
                resp = page.request.post(
                    f"/api/studies/{sid}/participants",
                    data={"code": f"P{i:03d}", "consent": True},
                    **api,
                )
                pid = resp.json()["id"]
                for action in (
                    "start_practice",
                    "end_practice",
                    "engage",
                    "start_trial",
                    "end_trial",
                ):
                    step = page.request.post(
                        f"/api/participants/{pid}/actions/{action}", data={}, **api
                    )
                    assert step.status == 200, step.text()
                page.request.post(
                    f"/api/participants/{pid}/actions/outcome", data={"success": True}, **api
                )
                pids.append(pid)

            urls = {}
            for i, pid in enumerate(pids):
                page.goto(f"/participants/{pid}/session")
                assert page.locator("#step").get_attribute("data-kind") == "tlx"
                page.click('[data-action="tlx_link"]')
                page.wait_for_load_state()
                assert page.locator("#tlx-link").count() == 1, f"participant {i}: no link"
                assert page.locator("#qr svg").count() == 1, f"participant {i}: no QR code"
                urls[pid] = page.locator("#tlx-link").get_attribute("href")
                cookie = next(c for c in context.cookies() if c["name"] == COOKIE)
                assert len(cookie["value"]) < 1000, len(cookie["value"])
            assert len(set(urls.values())) == PARTICIPANTS
            for pid, url in urls.items():  # the early ones too, after all were issued
                page.goto(f"/participants/{pid}/session")
                assert page.locator("#tlx-link").get_attribute("href") == url
                assert page.locator("#qr svg").count() == 1
        finally:
            browser.close()
