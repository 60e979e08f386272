"""An experiment job on a real Ray cluster, from the jobs page in headless Chromium
(issue 15): ``gelloforce serve`` with ``ray_address`` set to the session's cluster
(tests/conftest.py's ``ray_cluster``: a head and a worker node started with ``ray start``
on 127.0.0.1), the experiment launched with the form's ``backend: ray``. The job page's
stage table shows each cell's stage, the node running it and its progress; its Cancel
button leaves no stage running on the cluster and every CPU free again.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, logged_in_page, serve

pytest.importorskip("ray")

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.timeout(900),
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]

PASSWORD = "jobs-ray-pass"
#: Far more than will run: the job is cancelled while it trains.
STEPS = 1_000_000


def _rows(page) -> dict[str, list[str]]:
    """Stage key -> the texts of its row (cell, stage, state, node, attempt, progress)."""
    return page.evaluate(
        "() => Object.fromEntries([...document.querySelectorAll('#stages tbody tr')]"
        ".map((r) => [r.dataset.stage, [...r.cells].map((c) => c.textContent)]))"
    )


def _until(condition, what: str, timeout_s: float = 600.0):
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.5)


def test_the_job_page_shows_ray_stages_and_cancels_them(tmp_path: Path, ray_cluster) -> None:
    from playwright.sync_api import sync_playwright

    # The server's default cancel grace (5 s): the driver cancels its tasks and writes
    # their final states well within it.
    env = {"GELLOFORCE_RAY_ADDRESS": ray_cluster.address}
    with (
        serve(tmp_path / "data", PASSWORD, control=False, env_extra=env) as base,
        sync_playwright() as pw,
        logged_in_page(pw, base, PASSWORD, "/jobs") as page,
    ):
        form = page.locator("#launch-experiment")
        for name, value in {
            "tasks": "nut_assembly",
            "inputs": "position,position+force",
            "seeds": "1",
            "rollouts": "1",
            "episodes": "2",
            "steps": str(STEPS),
        }.items():
            form.locator(f'input[name="experiment.{name}"]').fill(value)
        form.locator('select[name="experiment.backend"]').select_option("ray")
        form.locator('button[type="submit"]').click()
        page.wait_for_url(re.compile(r"/jobs/\d+$"))

        def training() -> list[list[str]]:
            return [
                row
                for key, row in _rows(page).items()
                if key.startswith("train/") and row[2] == "running" and "/" in row[5]
            ]

        running = _until(training, "a training stage with progress on the page")
        assert page.locator("#job-status").inner_text() == "running"
        assert "(ray backend)" in page.locator("#stages-backend").inner_text()
        rows = _rows(page)
        assert len(rows) == 1 + 2 * 2  # record the task, train + eval each input set
        cell, kind, _, node, attempt, progress = running[0]
        assert kind == "train" and cell.startswith("nut_assembly/position")
        # The node's address (Ray advertises this machine's own for 127.0.0.1) and the
        # start of its Ray id (nodes of one machine share the address).
        assert re.fullmatch(r"\d+\.\d+\.\d+\.\d+ \([0-9a-f]{8}\)", node), node
        assert attempt == "1" and progress.endswith(f"/ {STEPS}"), progress
        assert rows["record/nut_assembly"][2] == "done"
        assert ray_cluster.stage_processes()

        page.once("dialog", lambda dialog: dialog.accept())  # Cancel asks first
        page.click("#cancel")
        _until(
            lambda: page.locator("#job-status").inner_text() == "cancelled",
            "the job to be cancelled",
            300,
        )

        def final_states() -> dict[str, str]:
            # The page reads the stages after the status: the table follows a tick later.
            states = {key: row[2] for key, row in _rows(page).items()}
            return states if "running" not in states.values() else {}

        states = _until(final_states, "the stage table's final states", 60)
    assert states.pop("record/nut_assembly") == "done"
    assert set(states.values()) == {"cancelled"}, states
    _until(lambda: not ray_cluster.stage_processes(), "the stage processes to end", 300)
    _until(lambda: (lambda c: c[0] == c[1])(ray_cluster.free_cpus()), "free CPUs", 300)
