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
    # The designs a benchmark compares say the responder's priority themselves.
    with running_virtual_gello(
        "--baud", str(baud), *extra, *extra_args, firmware_priority=False
    ) as path:
        yield path


class TreeFinder:
    """Import ``gelloforce`` and ``gelloforce.<folder>`` from a checkout's folders (an old
    revision's, whose ``gelloforce/`` may have no links yet) instead of the installed package; deeper modules follow
    from their parents' paths. Insert it first in ``sys.meta_path`` of a fresh process,
    before anything imports gelloforce (benchmarks/experiment_speed.py)."""

    def __init__(self, tree: Path) -> None:
        self.tree = tree

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> object:
        import importlib.util

        parts = fullname.split(".")
        if parts[0] != "gelloforce" or len(parts) > 2:
            return None
        folder = self.tree / ("gelloforce" if len(parts) == 1 else parts[1])
        init = folder / "__init__.py"
        if not init.is_file():
            return None
        return importlib.util.spec_from_file_location(
            fullname, init, submodule_search_locations=[str(folder)]
        )


def import_from_tree(tree: Path) -> None:
    """Make this process import gelloforce from ``tree`` (see :class:`TreeFinder`)."""
    if "gelloforce" in sys.modules:
        raise RuntimeError("gelloforce is already imported in this process")
    sys.meta_path.insert(0, TreeFinder(tree))  # type: ignore[arg-type]


def cpu_model() -> str:
    """The CPU's model name as ``lscpu`` gives it (figures are quoted with it)."""
    import subprocess

    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown (no lscpu)"
    fields = dict(line.split(":", 1) for line in lscpu.splitlines() if ":" in line)
    name = fields.get("Model name", "unknown").strip()
    flags = fields.get("Flags", "").split()
    simd = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16") if f in flags]
    return f"{name} ({', '.join(simd) or 'no AVX2'})"
