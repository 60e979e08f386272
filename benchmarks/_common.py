"""Helpers shared by the benchmark scripts: percentiles and a virtual GELLO on a pty."""

from __future__ import annotations

import os
import subprocess
import sys
import types
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def use_checkout_tests() -> None:
    """Make ``import tests...`` find this checkout's test helpers.

    The ``lerobot-bench`` extra brings draccus, which installs a top-level ``tests``
    package into site-packages; a regular package there beats the checkout's namespace
    ``tests`` (docs/screenshots.py does the same).
    """
    module = sys.modules.get("tests")
    if module is not None and str(ROOT / "tests") in list(getattr(module, "__path__", [])):
        return
    tests = types.ModuleType("tests")
    tests.__path__ = [str(ROOT / "tests")]
    sys.modules["tests"] = tests


def percentiles_ms(samples_s: list[float]) -> tuple[float, float]:
    arr = np.asarray(samples_s) * 1e3
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


@contextmanager
def virtual_gello_process(
    baud: int = 4_000_000, initial_q: list[float] | None = None, *extra_args: str
):
    """`gelloforce virtual-gello` in its own process (own GIL, as a real USB adapter would be)."""
    extra = ["--initial-q", ",".join(f"{v:.6f}" for v in initial_q)] if initial_q else []
    extra += list(extra_args)
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelloforce.app.cli", "virtual-gello", "--baud", str(baud), *extra],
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
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            # Starved of CPU (the in-process FR3 baseline takes both cores): do not wait.
            proc.kill()
            proc.wait()
