"""Helpers shared by the benchmark scripts: percentiles and a virtual GELLO on a pty."""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager

import numpy as np


def percentiles_ms(samples_s: list[float]) -> tuple[float, float]:
    arr = np.asarray(samples_s) * 1e3
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


@contextmanager
def virtual_gello_process(baud: int = 4_000_000):
    """`gelloforce virtual-gello` in its own process (own GIL, as a real USB adapter would be)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", "--baud", str(baud)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ},
    )
    try:
        line = proc.stdout.readline()
        if "/dev/" not in line:
            raise RuntimeError(f"virtual GELLO did not start: {line}{proc.stdout.read()}")
        path = next(tok for tok in line.split() if tok.startswith("/dev/"))
        yield path
    finally:
        proc.terminate()
        proc.wait(timeout=10)
