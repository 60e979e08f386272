"""The study form's k_f in headless Chromium: required where the chosen controller has a
gain, and moved along when another controller is chosen (frontend/static/studies.js), so
a blank k_f is not sent as if it meant 0. ``gelloforce serve`` runs as a subprocess."""

from __future__ import annotations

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

PASSWORD = "study-kf-required-pass"


def test_kf_is_required_where_the_chosen_controller_has_a_gain(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with (
        serve(tmp_path / "data", PASSWORD, control=False) as base,
        sync_playwright() as pw,
        logged_in_page(pw, base, PASSWORD, "/studies") as page,
    ):
        form = page.locator("#new-study")
        a_kf, b_kf = form.locator('input[name="a_kf"]'), form.locator('input[name="b_kf"]')

        def required(field) -> bool:
            return bool(field.evaluate("e => e.required"))

        assert not required(a_kf) and required(b_kf)  # none / fp by default
        form.locator('select[name="b_law"]').select_option("none")
        assert not required(b_kf)
        form.locator('select[name="a_law"]').select_option("fp_jacobian")
        assert required(a_kf)
        # A blank k_f for fp_jacobian: the browser refuses to send the form.
        form.locator('input[name="name"]').fill("Kf study")
        a_kf.fill("")
        assert a_kf.evaluate("e => e.validity.valueMissing")
        form.locator('button[type="submit"]').click()
        assert page.url.endswith("/studies")
        assert page.locator("table.list tbody").inner_text().strip() == "No studies yet."
