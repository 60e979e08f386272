"""The operator console on a real-rig control process (FR3 adapter, franka-sim on
127.0.0.1, the virtual GELLO on a pty) in headless Chromium: a lost robot shows as the
rig's fault with the **Recover robot** button; recover, then engage, works (issue 13).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from tests.app.browser_support import CHROMIUM, operator_page, serve
from tests.sim.virtual_gello_cli import initial_q_arg, running_virtual_gello

pytest.importorskip("pylibfranka")

from tests.control.follower.franka_sim_server import (
    franka_sim_python,
    running_franka_sim,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian chromium not installed at /usr/bin/chromium"
    ),
]
PASSWORD = "recover-test-pass"
#: franka-sim's FR3 start pose (tests/control/follower/test_fr3_franka_sim.py): the GELLO
#: starts there too, so engage is allowed at once.
SIM_Q0 = (0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785)


def _robot_process_pid(control_pid: int) -> int:
    children = Path(f"/proc/{control_pid}/task/{control_pid}/children").read_text().split()
    for pid in children:
        if b"gelloforce.control.follower.fr3_realtime" in Path(f"/proc/{pid}/cmdline").read_bytes():
            return int(pid)
    raise AssertionError(f"no robot process among {children}")


def _status(page) -> dict:
    return page.request.get("/api/control/health").json()["status"] or {}


def test_a_lost_robot_shows_its_fault_and_recover_brings_it_back(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    from gelloforce.control.calibration import GelloCalibration

    python, why = franka_sim_python()
    if python is None:
        pytest.skip(why)
    calibration = GelloCalibration().save(tmp_path / "gello.toml")
    with running_virtual_gello("--initial-q", initial_q_arg((*SIM_Q0, 0.0))) as port:
        rig = (
            f"--follower fr3 --robot 127.0.0.1 --leader-port {port} "
            # The robot's death is seen by its process ending, not by the state's age;
            # the age watchdog only needs to ride out franka-sim (a Python 1 kHz server)
            # falling behind while the machine is loaded, e.g. by a Ray cluster starting.
            f"--calibration {calibration} --robot-timeout-s 2.0"
        )
        with (
            running_franka_sim(python, tmp_path),
            serve(
                tmp_path / "data",
                PASSWORD,
                control=True,
                env_extra={"GELLOFORCE_CONTROL_RIG": rig, "GELLOFORCE_CONTROL_CAMERAS": ""},
            ) as base,
            sync_playwright() as pw,
            operator_page(
                pw, tmp_path / "profile", base, PASSWORD, ready_timeout_ms=120_000
            ) as page,
        ):
            page.on("dialog", lambda dialog: dialog.accept())  # the operator confirms
            # "ready" is the process's state; its first answered status may come later
            # on a loaded machine (a CI run beside two trainings read {} here).
            deadline = time.monotonic() + 60
            while not (status := _status(page)) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert status["can_recover"] and not status["sim"] and status["fault"] is None
            assert page.locator("#recover-row").is_hidden()  # no fault, no button
            page.click('button[data-cmd="engage"]')
            page.wait_for_function(
                "document.querySelector('#cmd-result').textContent.startsWith('engage: ok')"
            )

            # The robot goes away (its 1 kHz process dies, as on a lost connection).
            control_pid = page.request.get("/api/control/health").json()["pid"]
            robot = _robot_process_pid(control_pid)
            os.kill(robot, signal.SIGKILL)
            page.wait_for_selector("#rig-fault:not([hidden])")
            fault = page.locator("#rig-fault").inner_text()
            assert "follower fault" in fault and "127.0.0.1" in fault, fault
            page.wait_for_selector("#recover-row:not([hidden])")
            page.screenshot(path=str(tmp_path / "fault.png"))
            status = _status(page)
            assert (
                not status["engaged"]
                and page.request.get("/api/control/health").json()["pid"] == control_pid
            )  # the control process stayed up

            page.click("#recover")
            page.wait_for_function(
                "document.querySelector('#cmd-result').textContent.startsWith('recover: ok')",
                timeout=60_000,
            )
            page.wait_for_selector("#rig-fault", state="hidden")
            assert page.locator("#recover-row").is_hidden()
            deadline = time.monotonic() + 20
            while _status(page).get("fault") is not None:
                assert time.monotonic() < deadline, _status(page)
                time.sleep(0.2)
            previous = page.locator("#cmd-result").text_content()
            page.click('button[data-cmd="engage"]')
            page.wait_for_function(
                "prev => document.querySelector('#cmd-result').textContent !== prev",
                arg=previous,
            )
            assert page.locator("#cmd-result").text_content().startswith("engage: ok")
            deadline = time.monotonic() + 10
            while not _status(page).get("engaged"):
                assert time.monotonic() < deadline, _status(page)
                time.sleep(0.2)
            page.screenshot(path=str(tmp_path / "recovered.png"))
