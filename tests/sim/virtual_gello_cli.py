"""`gelloforce virtual-gello` as a process of its own, for tests that need a real pty."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager


@contextmanager
def running_virtual_gello(*extra: str) -> Iterator[str]:
    """Start it with ``extra`` flags; yields its pty's path; stopped (killed if need be)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", *extra],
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
