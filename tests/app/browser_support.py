"""Helpers for the browser tests: a real `gelloforce serve` subprocess and headless Chromium."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
PROJECT_ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_serve(
    data_dir: Path,
    password: str,
    *,
    control: bool,
    viser: bool = False,
    log_name: str = "serve.log",
    env_extra: dict[str, str] | None = None,
) -> tuple[subprocess.Popen, str]:
    """Start ``gelloforce serve`` on free ports and wait until it answers; returns (process, base URL)."""
    port = free_port()
    env = dict(os.environ)
    env.update(
        GELLOFORCE_ADMIN_PASSWORD=password,
        GELLOFORCE_CONTROL_COMMAND=f"tcp://127.0.0.1:{free_port()}",
        GELLOFORCE_CONTROL_TELEMETRY=f"tcp://127.0.0.1:{free_port()}",
        OMP_NUM_THREADS="1",
    )
    env.update(env_extra or {})
    argv = [
        sys.executable,
        "-m",
        "gelloforce.app.cli",
        "serve",
        "--data-dir",
        str(data_dir),
        "--port",
        str(port),
    ]
    argv += ["--viser-port", str(free_port()) if viser else "0"]
    if not control:
        argv.append("--no-control")
    log_path = data_dir.parent / log_name
    with log_path.open("w") as log:
        proc = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=PROJECT_ROOT
        )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        if proc.poll() is not None:
            raise RuntimeError(
                f"serve exited with {proc.returncode}: {log_path.read_text()[-2000:]}"
            )
        try:
            with urllib.request.urlopen(base + "/login", timeout=2) as resp:
                if resp.status == 200:
                    return proc, base
        except OSError:
            pass
        if time.monotonic() > deadline:
            stop_serve(proc)
            raise RuntimeError("serve did not come up")
        time.sleep(0.3)


def stop_serve(proc: subprocess.Popen) -> None:
    """SIGTERM (a clean shutdown), SIGKILL after 20 s."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@contextmanager
def serve(
    data_dir: Path,
    password: str,
    *,
    control: bool,
    viser: bool = False,
    env_extra: dict[str, str] | None = None,
) -> Iterator[str]:
    """Run ``gelloforce serve`` on free ports; yields the base URL; SIGTERM at the end."""
    proc, base = start_serve(data_dir, password, control=control, viser=viser, env_extra=env_extra)
    try:
        yield base
    finally:
        stop_serve(proc)


def log_in(page: Any, password: str, lands_on: str) -> None:
    """Fill the login form the page is showing as the admin, and wait until the app has
    sent the browser on to the URL matching ``lands_on`` (a regular expression)."""
    page.fill('input[name="username"]', "admin")
    page.fill('input[name="password"]', password)
    page.click('button[type="submit"]')
    page.wait_for_url(re.compile(lands_on))


@contextmanager
def logged_in_page(pw: Any, base: str, password: str, path: str) -> Iterator[Any]:
    """Headless Chromium on ``base`` + ``path``, logged in as admin (the login form the
    page sends to brings it back there); the browser closes when the block ends."""
    browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
    try:
        page = browser.new_page(base_url=base)
        page.set_default_timeout(30_000)
        page.goto(path)
        log_in(page, password, re.escape(path) + "$")
        yield page
    finally:
        browser.close()


@contextmanager
def operator_page(
    pw: Any, profile_dir: Path, base: str, password: str, ready_timeout_ms: int = 90_000
) -> Iterator[Any]:
    """Headless Chromium on ``base``'s operator page, logged in as admin, the rig ready.

    What every operator-page test does first; the browser closes when the block ends.
    """
    context = pw.chromium.launch_persistent_context(
        str(profile_dir),
        executable_path=str(CHROMIUM),
        args=CHROMIUM_ARGS,
        headless=True,
        base_url=base,
    )
    try:
        page = context.new_page()
        page.set_default_timeout(30_000)
        page.goto("/operator")
        log_in(page, password, r"/operator$")
        page.wait_for_function(
            "document.querySelector('#rig-state').textContent === 'ready'",
            timeout=ready_timeout_ms,
        )
        yield page
    finally:
        context.close()


def wait_recorded_steps(page: Any, steps: int, timeout_s: float = 30.0) -> int:
    """Wait until the episode being recorded has ``steps`` ticks (as the control process
    reports them through the web app's health), instead of sleeping for a time that
    records that many only on a fast enough machine. Returns the count seen."""
    from tests.waiting import wait_for

    def recorded() -> int:
        status = page.request.get("/api/control/health").json().get("status") or {}
        count = int(status.get("episode_steps") or 0)
        return count if status.get("recording") and count >= steps else 0

    return wait_for(recorded, timeout_s, f"{steps} recorded ticks", poll_s=0.2)
