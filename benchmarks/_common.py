"""Helpers shared by the benchmark scripts: percentiles and a virtual GELLO on a pty."""

from __future__ import annotations

import sys
import types
from collections.abc import Iterator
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
) -> Iterator[str]:
    """`gelloforce virtual-gello` in its own process (own GIL, as a real USB adapter would be).

    The tests' launcher (``tests/sim/virtual_gello_cli.py``): killed if it does not stop,
    as when the in-process FR3 baseline starves it of CPU.
    """
    use_checkout_tests()
    from tests.sim.virtual_gello_cli import initial_q_arg, running_virtual_gello

    extra = ["--initial-q", initial_q_arg(initial_q)] if initial_q else []
    with running_virtual_gello("--baud", str(baud), *extra, *extra_args) as path:
        yield path
