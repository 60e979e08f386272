"""Take the screenshots in docs/web.md from a real `gelloforce serve` (simulated rig, Viser).

    MUJOCO_GL=egl .venv/bin/python docs/screenshots.py        # writes docs/img/*.png

Runs a two-participant study through the API (the guided session as the console drives
it), records two demonstrations, then photographs the operator view (engaged), one
session page (practice running), a session page refusing a trial on a disengaged rig,
the results page (with the trial outcomes) and, while ``stress-ng`` keeps every core
busy, the operator view's "slow loop" badge, in headless Chromium. Uses the test
suite's helpers for starting the server and logging in, so it exercises the same paths.
"""

from __future__ import annotations

import sys
import tempfile
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# The `lerobot-bench` extra brings draccus, which installs a top-level `tests` package
# into site-packages; a regular package there beats this checkout's namespace `tests`,
# so name ours explicitly before importing the suite's helpers.
_tests = types.ModuleType("tests")
_tests.__path__ = [str(ROOT / "tests")]
sys.modules["tests"] = _tests

import httpx  # noqa: E402

from tests.app.browser_support import CHROMIUM, CHROMIUM_ARGS, serve  # noqa: E402
from tests.app.conftest import TLX_KEYS, login, run_session, study_body  # noqa: E402

PASSWORD = "screenshots"
OUT = ROOT / "docs" / "img"


def _wait_ready(client: httpx.Client) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        health = client.get("/api/control/health").json()
        if health["state"] == "ready" and health["status"]:
            return
        time.sleep(0.5)
    raise SystemExit("rig never became ready")


def _prepare(base: str) -> tuple[int, int]:
    """A finished two-participant study and a third participant mid-practice: (study, participant)."""
    with httpx.Client(base_url=base, timeout=30) as client:
        client.headers["X-CSRF-Token"] = login(client, password=PASSWORD)
        _wait_ready(client)
        body = study_body(name="Nut assembly, FP vs original", practice_duration_s=120)
        body["condition_b"]["k_f"] = 0.02
        sid = client.post("/api/studies", json=body).json()["id"]
        ratings = {
            "P01": ({k: 35 for k in TLX_KEYS}, {k: 60 for k in TLX_KEYS}),
            "P02": ({k: 50 for k in TLX_KEYS}, {k: 25 for k in TLX_KEYS}),
        }
        for code, (first, second) in ratings.items():
            pid = client.post(
                f"/api/studies/{sid}/participants", json={"code": code, "consent": True}
            ).json()["id"]
            run_session(client, pid, {1: first, 2: second})
        for _ in range(2):  # before P03's practice, which records too (one episode at a time)
            client.post("/api/control/episode/start", json={})
            time.sleep(1.0)
            client.post("/api/control/episode/stop", json={"success": True})
        pid = client.post(
            f"/api/studies/{sid}/participants", json={"code": "P03", "consent": True}
        ).json()["id"]
        client.post(f"/api/participants/{pid}/actions/start_practice", json={})
        # P04 is at the trial with the rig disengaged (the page will refuse the trial).
        refused = client.post(
            f"/api/studies/{sid}/participants", json={"code": "P04", "consent": True}
        ).json()["id"]
        return sid, pid, refused


def _disengaged_trial_step(base: str, practising: int, participant_id: int) -> None:
    """P03's practice ended (photographed running already), P04 through practice, then
    the rig disengaged."""
    with httpx.Client(base_url=base, timeout=30) as client:
        client.headers["X-CSRF-Token"] = login(client, password=PASSWORD)
        client.post(f"/api/participants/{practising}/actions/end_practice", json={})
        for action in ("start_practice", "end_practice"):
            resp = client.post(f"/api/participants/{participant_id}/actions/{action}", json={})
            assert resp.status_code == 200, resp.text
        client.post("/api/control/disengage")


def _slow_loop_shot(page) -> bool:
    """The operator page while stress-ng loads every core: the badge says "slow loop"
    once the loop ticks more than 5 % below its rate (False if it never did in 90 s)."""
    import os
    import subprocess

    hogs = subprocess.Popen(
        ["stress-ng", "--cpu", str(4 * (os.cpu_count() or 2)), "--timeout", "120"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        page.goto("/operator")
        page.wait_for_function(
            "document.querySelector('#rig-state').textContent === 'slow loop'", timeout=90_000
        )
        time.sleep(2)  # the plots fill a little
        page.screenshot(path=str(OUT / "operator_slow_loop.png"), full_page=True)
        return True
    except Exception as exc:  # a machine fast enough to hold the rate anyway
        print(f"no slow-loop screenshot: {exc}")
        return False
    finally:
        hogs.terminate()
        hogs.wait()


def main() -> int:
    from playwright.sync_api import sync_playwright

    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp) / "data"
        with serve(data_dir, PASSWORD, control=True, viser=True) as base, sync_playwright() as pw:
            sid, pid, refused_pid = _prepare(base)
            browser = pw.chromium.launch(
                executable_path=str(CHROMIUM),
                args=[a for a in CHROMIUM_ARGS if a != "--disable-gpu"] + ["--use-gl=swiftshader"],
            )
            page = browser.new_page(viewport={"width": 1280, "height": 900}, base_url=base)
            page.goto("/login")
            page.fill('input[name="username"]', "admin")
            page.fill('input[name="password"]', PASSWORD)
            page.click('button[type="submit"]')
            page.wait_for_load_state()

            page.goto("/operator")
            page.wait_for_function(
                "document.querySelector('#ws-state').textContent.includes('live')"
            )
            page.click('[data-cmd="engage"]')
            page.wait_for_function("document.querySelector('#rig-state').textContent === 'engaged'")
            time.sleep(8)  # Viser loads its meshes; the plots fill their window
            page.screenshot(path=str(OUT / "operator.png"), full_page=True)

            page.goto(f"/participants/{pid}/session")
            time.sleep(1.5)
            page.screenshot(path=str(OUT / "session.png"), full_page=True)

            _disengaged_trial_step(base, pid, refused_pid)
            page.goto(f"/participants/{refused_pid}/session")
            page.click('button[data-action="start_trial"]')
            page.wait_for_selector(".flash.error")
            page.screenshot(path=str(OUT / "session_not_engaged.png"), full_page=True)

            page.goto(f"/studies/{sid}/results")
            page.wait_for_function(
                "() => { const i = document.querySelector('#boxplot'); return i && i.complete && i.naturalWidth > 0; }"
            )
            page.screenshot(path=str(OUT / "results.png"), full_page=True)
            slow = _slow_loop_shot(page)
            browser.close()
    names = ["operator", "session", "session_not_engaged", "results"]
    for name in names + (["operator_slow_loop"] if slow else []):
        print(OUT / f"{name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
