"""Job pages in headless Chromium (issue 30, item 18): after a job succeeds its launch
banner goes and Cancel is visibly disabled; Cancel on a running job asks first (dismiss
keeps it running, accept cancels it); a training page draws its loss with axes and a
legend; an evaluation page shows rollouts and successes instead of an empty loss.
``gelloforce serve`` runs as a subprocess; the jobs are real ``gelloforce train`` and
``gelloforce eval`` processes (MuJoCo rollouts)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from gelloforce.episode.synthetic import write_synthetic_dataset
from tests.app.browser_support import CHROMIUM, logged_in_page, serve

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.timeout(600),
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "job-pages-pass"
DONE = "['succeeded', 'failed', 'cancelled', 'lost'].includes(document.querySelector('#job-status').textContent)"


def _launch(page, kind: str, fields: dict[str, str]) -> int:
    page.goto("/jobs")
    form = page.locator(f"#launch-{kind}")
    for name, value in fields.items():
        field = form.locator(f'[name="{kind}.{name}"]')
        if field.evaluate("el => el.tagName") == "SELECT":
            field.select_option(value)
        else:
            field.fill(value)
    form.locator('button[type="submit"]').click()
    page.wait_for_url(re.compile(r"/jobs/\d+$"))
    return int(page.url.rsplit("/", 1)[1])


def _legend_drawn(page) -> bool:
    """Pixels in the legend strip above the plot's frame (nothing else is drawn there)."""
    return page.evaluate(
        "() => { const c = document.querySelector('#loss-plot');"
        " const d = c.getContext('2d').getImageData(60, 6, 260, 10).data;"
        " for (let i = 3; i < d.length; i += 4) if (d[i] > 0) return true; return false; }"
    )


def test_finished_running_and_eval_job_pages(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    data = tmp_path / "data"
    write_synthetic_dataset(
        data / "episodes" / "synthetic", 4, num_steps=30, cameras=("wrist", "scene")
    )
    shots = os.environ.get("GELLOFORCE_SCREENSHOTS")
    with (
        serve(data, PASSWORD, control=False) as base,
        sync_playwright() as pw,
        logged_in_page(pw, base, PASSWORD, "/jobs") as page,
    ):
        # A short training: the banner says it launched, then goes once it succeeded.
        train_id = _launch(
            page,
            "train",
            {"data": "episodes/synthetic", "preset": "small", "steps": "20"},
        )
        assert f"job {train_id} (train) launched" in page.locator(".flash").inner_text()
        page.wait_for_function(DONE, timeout=240_000)
        assert page.locator("#job-status").inner_text() == "succeeded"
        page.wait_for_function("document.querySelectorAll('.flash').length === 0")
        cancel = page.locator("#cancel")
        assert cancel.is_disabled()
        assert float(cancel.evaluate("el => getComputedStyle(el).opacity")) < 0.6
        page.wait_for_function("document.querySelector('#p-loss').textContent !== '—'")
        assert _legend_drawn(page)
        if shots:
            page.screenshot(path=str(Path(shots) / "job_train.png"), full_page=True)

        # A long one: Cancel asks; dismissing keeps it running, accepting cancels it.
        long_id = _launch(
            page, "train", {"data": "episodes/synthetic", "preset": "small", "steps": "1000000"}
        )
        page.wait_for_function("document.querySelector('#job-status').textContent === 'running'")
        asked: list[str] = []

        def dismiss(dialog) -> None:
            asked.append(dialog.message)
            dialog.dismiss()

        page.once("dialog", dismiss)
        page.locator("#cancel").click()
        assert asked and f"Cancel job {long_id} (train)?" in asked[0]
        assert "checkpoint" in asked[0]
        assert page.url.endswith(f"/jobs/{long_id}")
        assert page.locator("#job-status").inner_text() == "running"
        page.once("dialog", lambda dialog: dialog.accept())
        page.locator("#cancel").click()
        page.wait_for_function(DONE, timeout=60_000)
        assert page.locator("#job-status").inner_text() == "cancelled"

        # An evaluation of the short run: rollouts and successes, no loss plot.
        eval_id = _launch(
            page,
            "eval",
            {"run": f"jobs/{train_id}/run", "task": "nut_assembly", "rollouts": "1"},
        )
        assert page.locator("#loss-plot").count() == 0
        assert page.locator("#p-loss").count() == 0
        page.wait_for_function(DONE, timeout=400_000)
        assert page.locator("#job-status").inner_text() == "succeeded", page.locator(
            "#log"
        ).inner_text()[-2000:]
        page.wait_for_function("document.querySelector('#p-rollouts').textContent === '1 / 1'")
        assert re.fullmatch(r"[01] of 1 \((0|100) %\)", page.locator("#p-successes").inner_text())
        assert eval_id > long_id
        if shots:
            page.screenshot(path=str(Path(shots) / "job_eval.png"), full_page=True)
