"""`gelloforce virtual-gello` as a process of its own, for tests that need a real pty."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import IO

from gelloforce.control.realtime_setup import VIRTUAL_GELLO_PRIORITY


def _drain(stream: IO[str]) -> None:
    for _ in stream:
        pass


@contextmanager
def running_virtual_gello(*extra: str, firmware_priority: bool = True) -> Iterator[str]:
    """Start it with ``extra`` flags; yields its pty's path; stopped (killed if need be).

    The responder runs at SCHED_FIFO ``VIRTUAL_GELLO_PRIORITY`` (unless ``extra`` names a
    priority, or ``firmware_priority`` is off) where the machine allows it: it stands for servo firmware, which answers
    whatever else the host runs. At normal priority, a machine with one core kept busy
    and a second test beside it left it unscheduled for the 3 x 3 read timeouts that
    trip the loop's bus watchdog (a real fault, on a bus that does not exist).
    """
    named = "--priority" in extra or not firmware_priority  # benchmarks choose their own
    priority = () if named else ("--priority", str(VIRTUAL_GELLO_PRIORITY))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", *priority, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        path = next((tok for tok in line.split() if tok.startswith("/dev/")), None)
        if path is None:
            raise RuntimeError(f"virtual GELLO did not start: {line}{proc.stdout.read()}")
        # Read what it prints from now on (a warning per malformed packet, say): a full
        # pipe would block its responder, which is the servo's silence again.
        threading.Thread(target=_drain, args=(proc.stdout,), daemon=True).start()
        yield path
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def initial_q_arg(values: Iterable[float]) -> str:
    """``--initial-q``'s value: comma-separated angles (rad)."""
    return ",".join(f"{float(v):.6f}" for v in values)
