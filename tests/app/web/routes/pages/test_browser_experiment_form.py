"""The experiment form in headless Chromium: the options results/table1_cpu_v5 was run
with are on it (flags as checkboxes), and a refused launch gives the form back as it
was filled in, ticks included. ``gelloforce serve`` runs as a subprocess."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, logged_in_page, serve

pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(300),
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "experiment-form-pass"


def test_a_refused_experiment_keeps_its_options_and_ticks(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    data = tmp_path / "data"
    with (
        serve(data, PASSWORD, control=False) as base,
        sync_playwright() as pw,
        logged_in_page(pw, base, PASSWORD, "/jobs") as page,
    ):
        form = page.locator("#launch-experiment")
        diagnostic = form.locator('input[type="checkbox"][name="experiment.diagnostic"]')
        assert not diagnostic.is_checked()
        miss = form.locator('input[name="experiment.miss_fraction"]')
        assert miss.get_attribute("placeholder") == "the expert's own (0)"
        form.locator('input[name="experiment.dart"]').fill("0.5")
        miss.fill("0.2")
        form.locator('input[name="experiment.select_rollouts"]').fill("10")
        diagnostic.check()
        form.locator('input[name="experiment.episodes"]').fill("1")  # refused: >= 2
        form.locator('button[type="submit"]').click()
        flash = page.locator("p.flash.error")
        flash.wait_for()
        assert "episodes" in (flash.text_content() or "")
        assert "No jobs yet." in (page.locator("#jobs").text_content() or "")
        form = page.locator("#launch-experiment")
        assert form.locator('input[name="experiment.dart"]').input_value() == "0.5"
        assert form.locator('input[name="experiment.miss_fraction"]').input_value() == "0.2"
        assert form.locator('input[name="experiment.select_rollouts"]').input_value() == "10"
        assert form.locator('input[type="checkbox"][name="experiment.diagnostic"]').is_checked()
        paper = form.locator('input[type="checkbox"][name="experiment.paper_protocol"]')
        assert not paper.is_checked()
        shots = os.environ.get("GELLOFORCE_SCREENSHOTS")
        if shots:
            page.screenshot(path=str(Path(shots) / "experiment_refused.png"), full_page=True)
