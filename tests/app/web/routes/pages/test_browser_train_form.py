"""The train form in headless Chromium (issue 30, items 14 and 16): a dataset with one
demonstration is refused before any job launches, saying how many are needed, and the
refusal leaves the form as the user filled it (not emptied, not back on a preset's
hours). ``gelloforce serve`` runs as a subprocess on a real data folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gelloforce.episode.synthetic import write_synthetic_dataset
from tests.app.browser_support import CHROMIUM, logged_in_page, serve

pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(300),
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "train-form-pass"


def test_one_episode_is_refused_before_launch_and_the_form_keeps_its_values(
    tmp_path: Path,
) -> None:
    from playwright.sync_api import sync_playwright

    data = tmp_path / "data"
    write_synthetic_dataset(data / "episodes" / "one", 1, num_steps=20, image_hw=(8, 8))
    with (
        serve(data, PASSWORD, control=False) as base,
        sync_playwright() as pw,
        logged_in_page(pw, base, PASSWORD, "/jobs") as page,
    ):
        # As the operator page's "Train a policy on these demonstrations" link opens it.
        page.goto("/jobs?kind=train&train.data=episodes/one#launch-train")
        form = page.locator("#launch-train")
        assert form.locator('input[name="train.data"]').input_value() == "episodes/one"
        form.locator('select[name="train.preset"]').select_option("small")
        form.locator('input[name="train.seed"]').fill("3")
        form.locator('input[name="train.steps"]').fill("50")
        form.locator('button[type="submit"]').click()
        flash = page.locator("p.flash.error")
        flash.wait_for()
        text = flash.text_content() or ""
        assert "1 successful episode(s)" in text and "at least 2" in text, text
        # Nothing launched: the list is empty and no job folder was made.
        assert "No jobs yet." in (page.locator("#jobs").text_content() or "")
        assert not (data / "jobs").exists() or not any((data / "jobs").iterdir())
        # The form is as it was filled in.
        form = page.locator("#launch-train")
        assert form.locator('input[name="train.data"]').input_value() == "episodes/one"
        assert form.locator('select[name="train.preset"]').input_value() == "small"
        assert form.locator('input[name="train.seed"]').input_value() == "3"
        assert form.locator('input[name="train.steps"]').input_value() == "50"
        shots = os.environ.get("GELLOFORCE_SCREENSHOTS")
        if shots:
            page.screenshot(path=str(Path(shots) / "train_refused.png"), full_page=True)
