"""From the operator page to a policy, in headless Chromium (issue 11).

Record demonstrations from the operator view (with the scene's cameras, so they can be
trained on), follow the page's link to the jobs page, launch a training job on them,
and watch step, loss and ETA update while it runs. Also: a k_f beyond the rig's range
is refused on the page with the range, never clamped silently.
"""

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

PASSWORD = "operator-train-pass"
EPISODES = 3
TRAIN_STEPS = 120  # logged every 10 steps: enough updates to see them move


def _result_after(page, previous: str) -> str:
    page.wait_for_function(
        "(prev) => { const t = document.querySelector('#cmd-result').textContent;"
        " return t && t !== prev && !t.endsWith('…'); }",
        arg=previous,
    )
    return page.locator("#cmd-result").inner_text()


def test_record_on_the_operator_page_and_train_through_the_jobs_page(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    from gelloforce.episode import list_episodes, load_episode

    data_dir = tmp_path / "data"
    with (
        serve(data_dir, PASSWORD, control=True) as base,
        sync_playwright() as pw,
        operator_page(pw, tmp_path / "profile", base, PASSWORD) as page,
    ):
        assert "wrist" in page.locator("#cameras").inner_text()

        # k_f beyond the rig's range: said so, nothing sent.
        page.wait_for_function("document.querySelector('#kf-range').textContent.includes('–')")
        page.fill("#kf-number", "0.5")
        page.dispatch_event("#kf-number", "change")
        warning = page.locator("#kf-warning")
        assert warning.is_visible() and "outside the range" in warning.inner_text()
        assert "0.1" in warning.inner_text()
        assert page.request.get("/api/control/health").json()["status"]["k_f"] != 0.5

        # Above the stable maximum only after a deliberate unlock, never by a slider click
        # (its top end was 5x the stable gain; issue 30, item 8).
        assert page.get_attribute("#kf", "max") == "0.02"
        page.fill("#kf-number", "0.05")
        page.dispatch_event("#kf-number", "change")
        assert "tick" in warning.inner_text() and "not applied" in warning.inner_text()
        assert page.request.get("/api/control/health").json()["status"]["k_f"] != 0.05
        page.check("#kf-unlock")
        assert page.get_attribute("#kf", "max") == "0.1"
        page.evaluate("document.querySelector('#cmd-result').textContent = ''")
        page.dispatch_event("#kf-number", "change")
        assert _result_after(page, "").startswith("kf: ok")  # its answer, before the next
        page.wait_for_function(
            "async () => (await (await fetch('/api/control/health')).json()).status.k_f === 0.05"
        )
        page.uncheck("#kf-unlock")
        page.fill("#kf-number", "0.015")
        page.evaluate("document.querySelector('#cmd-result').textContent = ''")
        page.dispatch_event("#kf-number", "change")
        assert _result_after(page, "").startswith("kf: ok")
        page.wait_for_function(
            "async () => (await (await fetch('/api/control/health')).json()).status.k_f === 0.015"
        )

        # Each command's own answer, by its response: the shared result line can be
        # overwritten by a late answer to an earlier command (seen once under stress-ng).
        def answered(path: str, click: str) -> dict:
            with page.expect_response(lambda r: r.url.endswith(path)) as response:
                page.click(click)
            assert response.value.ok, response.value.text()
            return response.value.json()

        for _ in range(EPISODES):
            answered("/api/control/episode/start", '[data-cmd="episode/start"]')
            wait_recorded_steps(page, 75)  # 1.5 s at 50 Hz
            stopped = answered(
                "/api/control/episode/stop", '[data-cmd="episode/stop"][data-body*="true"]'
            )
            assert str(stopped["reply"]["path"]).endswith(".hdf5"), stopped

        # The page's link opens the train form on the operator's demonstrations.
        page.click("#train-link")
        page.wait_for_url(re.compile(r"/jobs\?"))
        form = page.locator("#launch-train")
        assert form.locator('input[name="train.data"]').input_value() == "episodes/operator"
        form.locator('select[name="train.preset"]').select_option("small")
        form.locator('input[name="train.steps"]').fill(str(TRAIN_STEPS))
        form.locator('button[type="submit"]').click()
        page.wait_for_url(re.compile(r"/jobs/\d+$"))

        seen: dict[str, set[str]] = {"step": set(), "loss": set(), "eta": set()}
        deadline = time.monotonic() + 200  # a clear failure before the 300 s pytest timeout
        status = ""
        while time.monotonic() < deadline:
            status = page.locator("#job-status").inner_text()
            if status not in ("queued", "running"):
                break
            if status == "running":
                for key in seen:
                    text = page.locator(f"#p-{key}").inner_text()
                    if text != "—":
                        seen[key].add(text)
            time.sleep(0.5)
        log = page.locator("#log").inner_text()
        assert status == "succeeded", (
            f"{status}: {page.locator('#job-reason').inner_text()}\n{log[-2000:]}"
        )
        # Progress moved while the job ran, not only at the end.
        assert len(seen["step"]) >= 2, seen
        assert seen["loss"] and seen["eta"], seen
        assert page.locator("#p-step").inner_text().startswith(str(TRAIN_STEPS))

    episodes = list_episodes(data_dir / "episodes" / "operator")
    assert len(episodes) == EPISODES
    for path in episodes:
        episode = load_episode(path)
        assert set(episode.images) == {"wrist", "scene"}
        assert episode.images["wrist"].shape[1:] == (48, 64, 3)
    runs = list((data_dir / "jobs").glob("*/run/policy_last.pt"))
    assert len(runs) == 1  # in the job's own folder, not nested under data/jobs/N/data/...
