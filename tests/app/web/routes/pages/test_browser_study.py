"""End to end in headless Chromium: a whole two-participant study against the simulated rig.

Log in, create a study, enrol two participants, run both guided sessions (consent,
practice with its timer, trial, outcome, TLX from the participant link on a second
browser, feedback), then the results page and the CSV export.
"""

from __future__ import annotations

import csv
import io
import re
import time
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
TLX_KEYS = ("mental", "physical", "temporal", "performance", "effort", "frustration")


def _wait_rig_ready(page, timeout_s: float = 120) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        health = page.request.get("/api/control/health").json()
        if health["state"] == "ready" and health["status"]:
            return health
        time.sleep(0.5)
    raise AssertionError(f"rig never became ready: {health}")


def _answer_tlx(participant_browser, url: str, values: dict[str, int], first: bool) -> None:
    context = participant_browser.new_context()  # a separate device: no cookies shared
    page = context.new_page()
    page.goto(url)
    assert page.locator("fieldset.scale").count() == 6
    assert page.get_by_text("How mentally demanding was the task?").is_visible()
    if first:  # an unanswered scale is caught before anything is sent
        for key in TLX_KEYS[:-1]:
            page.locator(f'input[type=range][data-key="{key}"]').fill(str(values[key]))
        page.get_by_role("button", name="Submit").click()
        assert (
            page.locator("#missing").is_visible()
            and "Frustration" in page.locator("#missing").inner_text()
        )
    for key in TLX_KEYS:
        page.locator(f'input[type=range][data-key="{key}"]').fill(str(values[key]))
    page.get_by_role("button", name="Submit").click()
    page.wait_for_selector("#thanks")
    page.goto(url)  # the link is spent
    assert "already used" in page.locator("#closed").inner_text()
    context.close()


def _wait_step_change(page, kind: str, timeout_s: float = 30) -> None:
    """The console reloads itself every few seconds until the participant's answers arrive."""
    from playwright.sync_api import Error

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if page.locator("#step").get_attribute("data-kind", timeout=5_000) != kind:
                return
        except Error:
            pass  # mid-reload
        time.sleep(0.5)
    raise AssertionError(f"step stayed {kind}")


REVEALING = re.compile(r"\b(fp|fp_jacobian|k_f|force|feedback law)\b|0\.02", re.IGNORECASE)


def _assert_blind(page) -> None:
    """What the participant may see of the console (the step and its messages) stays blind."""
    from playwright.sync_api import Error

    try:
        texts = [page.locator("#step").inner_text(timeout=5_000)]
        texts += page.locator(".flash").all_inner_texts()
        texts += page.locator("#rig-log").all_inner_texts()
    except Error:
        return  # mid-reload (the TLX wait reloads the page)
    for text in texts:
        assert not REVEALING.search(text), text


def _run_session(
    page, participant_browser, ratings: dict[int, dict[str, int]], tlx_urls: list[str]
) -> list[str]:
    kinds: list[str] = []
    first_tlx = True
    for _ in range(40):
        step = page.locator("#step")
        kind, running = (
            step.get_attribute("data-kind"),
            step.get_attribute("data-in-progress") == "true",
        )
        kinds.append(kind)
        if kind == "done":
            return kinds
        if kind == "consent":
            page.click('[data-action="consent"]')
        elif kind == "practice" and not running:
            page.click('[data-action="start_practice"]')
        elif kind == "practice":
            assert re.match(r"\d:\d\d", page.locator("#timer").inner_text())
            page.click('[data-action="end_practice"]')
        elif kind == "trial" and running:
            page.click('[data-action="end_trial"]')
        elif kind == "trial":  # measured with the rig engaged: Engage on this page first
            page.click('[data-action="engage"]')
            page.wait_for_load_state()
            assert "rig engaged" in page.locator(".flash").inner_text()
            page.click('[data-action="start_trial"]')
        elif kind == "outcome":
            page.check('input[name="success"][value="yes"]')
            page.fill('textarea[name="notes"]', "placed the nut")
            page.click('[data-action="outcome"]')
        elif kind == "tlx":
            period = int(
                re.search(r"period (\d)", page.locator("#step-title").inner_text()).group(1)
            )
            # Each TLX step starts without a link: never the previous step's, used one.
            assert page.locator("#tlx-link").count() == 0 and page.locator("#qr").count() == 0
            page.click('[data-action="tlx_link"]')
            url = page.locator("#tlx-link").get_attribute("href")
            assert page.locator("#qr svg").count() == 1
            assert url not in tlx_urls
            tlx_urls.append(url)
            _answer_tlx(participant_browser, url, ratings[period], first_tlx)
            first_tlx = False
            _wait_step_change(page, "tlx")
        elif kind == "feedback":
            page.fill('textarea[name="feedback"]', "the second one felt heavier")
            page.click('[data-action="feedback"]')
        else:
            raise AssertionError(f"unexpected step {kind}")
        page.wait_for_load_state()
        error = page.locator(".flash.error")
        assert error.count() == 0, error.first.inner_text()
        _assert_blind(page)
    raise AssertionError(f"session did not finish: {kinds}")


def test_two_participant_study_end_to_end(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    data_dir = tmp_path / "data"
    with serve(data_dir, PASSWORD, control=True) as base, sync_playwright() as pw:
        experimenter = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile-experimenter"),
            executable_path=str(CHROMIUM),
            args=CHROMIUM_ARGS,
            headless=True,
            base_url=base,
        )
        participant_browser = pw.chromium.launch(
            executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True
        )
        try:
            page = experimenter.new_page()
            page.set_default_timeout(30_000)
            page.goto("/studies")
            assert "/login" in page.url
            log_in(page, PASSWORD, r"/studies$")
            _wait_rig_ready(page)

            # Condition B with a k_f the rig would refuse: refused, naming the limit, and
            # the form comes back with what was typed.
            page.fill('#new-study input[name="name"]', "Nut study")
            page.fill('#new-study textarea[name="protocol"]', "Greet, consent, practise, trial.")
            page.fill('#new-study input[name="b_kf"]', "0.5")
            page.click('#new-study button[type="submit"]')
            page.wait_for_load_state()
            refused = page.locator(".flash.error").inner_text()
            assert "study not created" in refused and "condition B" in refused
            assert "[0, 0.1]" in refused and "0.02" in refused
            assert page.locator('#new-study input[name="name"]').input_value() == "Nut study"
            assert "Greet" in page.locator('#new-study textarea[name="protocol"]').input_value()
            page.goto("/studies")
            assert page.locator("table.list tbody").inner_text().strip() == "No studies yet."
            # The default offered for B is the stable maximum, which the rig accepts.
            assert page.locator('#new-study input[name="b_kf"]').input_value() == "0.02"
            page.fill('#new-study input[name="name"]', "Nut study")
            # Condition B also switches leader compensation on (issue 17).
            assert not page.locator('#new-study input[name="b_comp"]').is_checked()
            page.check('#new-study input[name="b_comp"]')
            page.click('#new-study button[type="submit"]')
            page.wait_for_url(re.compile(r"/studies/\d+$"))
            study_url = page.url

            ratings = {
                "P01": {1: dict.fromkeys(TLX_KEYS, 30), 2: dict.fromkeys(TLX_KEYS, 70)},
                "P02": {1: dict.fromkeys(TLX_KEYS, 45), 2: dict.fromkeys(TLX_KEYS, 20)},
            }
            tlx_urls: list[str] = []
            for code, answers in ratings.items():
                page.goto(study_url)
                page.fill('#enroll input[name="code"]', code)
                page.fill('#enroll input[name="age_years"]', "29")
                page.select_option('#enroll select[name="robot_experience"]', "little")
                page.click('#enroll button[type="submit"]')
                page.wait_for_url(study_url)  # back on the study page, ready for the next one
                assert f"participant {code} enrolled" in page.locator(".flash").inner_text()
                page.click(f'tr[data-code="{code}"] a')
                page.wait_for_url(re.compile(r"/participants/\d+/session$"))
                kinds = _run_session(page, participant_browser, answers, tlx_urls)
                assert kinds[0] == "consent" and kinds.count("tlx") == 2
                log = page.locator("#rig-log").inner_text()
                assert "controller switch: confirmed" in log and "start recording: started" in log
            assert len(set(tlx_urls)) == 4  # a fresh link for each of the four TLX steps

            page.goto(study_url)
            assert page.locator("#progress").inner_text() == "2 of 2 done"
            page.click("text=Results")
            assert page.locator("#n-pairs").inner_text() == "2"
            assert page.locator("#table2 tbody tr").count() >= 6
            # The outcomes entered after each trial are in the results (issue 30, item 1).
            outcomes = page.locator("#trial-outcomes").inner_text()
            assert "Success" in outcomes and "2/2 (100 %" in outcomes and "Task time" in outcomes
            page.wait_for_function(
                "() => { const i = document.querySelector('#boxplot'); return i.complete && i.naturalWidth > 0; }"
            )
            # The plot fits its container (it is 1536 px wide as a PNG).
            fits = page.evaluate(
                "() => { const i = document.querySelector('#boxplot');"
                " return [i.getBoundingClientRect().right, document.querySelector('main').getBoundingClientRect().right,"
                " document.documentElement.scrollWidth, window.innerWidth]; }"
            )
            assert fits[0] <= fits[1] + 1 and fits[2] <= fits[3], fits
            with page.expect_download() as download:
                page.click("#export-csv")
            text = Path(download.value.path()).read_text()
            rows = list(csv.DictReader(io.StringIO(text)))
            assert len(rows) == 2 * 2 * 6 and {r["participant"] for r in rows} == {"P01", "P02"}
        finally:
            participant_browser.close()
            experimenter.close()
    from gelloforce.episode import load_episode

    episodes = list((data_dir / "episodes" / "studies").rglob("*.hdf5"))
    metas = [load_episode(path, load_images=False).metadata for path in episodes]
    # One practice and one trial per participant and condition.
    assert sorted(m["phase"] for m in metas) == ["practice"] * 4 + ["trial"] * 4
    # Every practice and trial ran under its condition, as the control process confirmed
    # and recorded it; each trial carries the outcome the experimenter entered.
    expected = {"A": ("none", 0.0, False), "B": ("fp", 0.02, True)}
    for meta in metas:
        ran = (meta["controller"], meta["k_f"], meta["compensation"])
        assert ran == expected[meta["condition"]], meta
        if meta["phase"] == "trial":
            assert meta["success"] is True and meta["outcome_notes"] == "placed the nut"
