"""control/parent_death.py: a child whose parent is already gone when it starts exits at
once, even from a parent that handles SIGTERM in Python (as uvicorn does: a forked
child keeps the handler, so a signal to itself would be swallowed); a child whose parent
is alive goes on. The parent-death signal itself is tested by killing real parents
(tests/learning/backends/test_pool_workers_die_with_driver.py, and the web app's
control child in tests/app/commands/test_serve_restart.py)."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys

import pytest

from gelloforce.control.parent_death import die_with_parent

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="parent-death signal: Linux"
)


def test_a_child_of_a_parent_already_gone_exits_even_under_a_python_sigterm_handler() -> None:
    previous = signal.signal(signal.SIGTERM, lambda *_: None)  # as uvicorn installs one
    try:
        # The pid given is not the child's parent: as if the parent had died before the
        # child's preexec ran (the child would then have been re-parented).
        orphan = subprocess.Popen(
            ["sleep", "30"],
            preexec_fn=functools.partial(die_with_parent, signal.SIGTERM, os.getpid() + 10**6),
        )
        assert orphan.wait(timeout=30) == 128 + signal.SIGTERM
        child = subprocess.Popen(
            [sys.executable, "-c", "pass"],
            preexec_fn=functools.partial(die_with_parent, signal.SIGTERM, os.getpid()),
        )
        assert child.wait(timeout=60) == 0
    finally:
        signal.signal(signal.SIGTERM, previous)
