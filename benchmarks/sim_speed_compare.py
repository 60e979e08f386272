"""Simulation speed of two checkouts, alternately in fresh processes: medians with ranges.

Usage: python benchmarks/sim_speed_compare.py --baseline-tree PATH [--tree PATH]
    [--runs 3] [--seconds 3] [--ticks 2000]

``--baseline-tree`` is another checkout of this repository (e.g. a ``git worktree add``
of the commit to compare against); ``--tree`` defaults to this one. Each run is one
process per tree, baseline first, alternating, so machine load hits both alike; every
process imports ``gelloforce`` from its tree (not from what is installed) and measures:

* one 1 ms physics step of the simulated Panda, p50 / p99 (free motion, a 50 Hz command,
  one step per ``advance`` as in benchmarks/sim_step.py, ``--seconds`` of simulated time);
* the real-time factor at 50 Hz: the stepped 50 Hz teleop loop on the sim rig
  (``task=None``, 20 physics steps per tick), as benchmarks/loop_rate.py measures it;
* the stepped 1 kHz tick, p50 / p99 (``loop_rate.stepped_once``, ``--ticks`` ticks).

The step timing is this script's own (``sim_step.time_physics_steps``, which uses only
the Follower API); the loop figures use the tree's own benchmarks/loop_rate.py.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: (key, label, unit) of each figure, in print order.
FIGURES = (
    ("step_p50_us", "one physics step p50", "us"),
    ("step_p99_us", "one physics step p99", "us"),
    ("rtf_50hz", "real-time factor at 50 Hz", "x"),
    ("tick_1khz_p50_ms", "stepped 1 kHz tick p50", "ms"),
    ("tick_1khz_p99_ms", "stepped 1 kHz tick p99", "ms"),
)


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def measure(tree: Path, seconds: float, ticks: int) -> dict[str, float | str]:
    """All figures for ``tree``, in this process (which must not have imported it yet)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # This checkout's helpers under their own name: the tree's loop_rate imports the
    # tree's own _common from the path inserted next.
    _load("_bench_common", HERE / "_common.py").import_from_tree(tree)
    sys.path.insert(0, str(tree / "benchmarks"))  # the tree's loop_rate and _common
    import numpy as np

    import gelloforce.sim.sim_follower as sim_follower

    sim_step = _load("_sim_step_timing", HERE / "sim_step.py")
    loop_rate = _load("_tree_loop_rate", tree / "benchmarks" / "loop_rate.py")
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    # The loop figures first, in a fresh rig, as benchmarks/loop_rate.py takes them.
    rig = build_sim_rig(SimRigConfig(task=None))
    times, _ = loop_rate.stepped_once(rig, ticks)
    tick_p50, tick_p99 = np.percentile(np.asarray(times) * 1e3, [50, 99])
    rig.reset(0)
    loop = loop_rate._loop(rig, 50.0)
    n = int(round(seconds * 50))
    t0 = time.perf_counter()
    for _ in range(n):
        loop.tick()
    rtf = seconds / (time.perf_counter() - t0)
    rig.close()

    per_step_s, _ = sim_step.time_physics_steps(
        sim_step.contact_follower(False), seconds, contact=False
    )
    step_p50, step_p99 = np.percentile(per_step_s * 1e6, [50, 99])
    return {
        "module": sim_follower.__file__ or "",
        "step_p50_us": float(step_p50),
        "step_p99_us": float(step_p99),
        "rtf_50hz": rtf,
        "tick_1khz_p50_ms": float(tick_p50),
        "tick_1khz_p99_ms": float(tick_p99),
    }


def _run_worker(tree: Path, seconds: float, ticks: int) -> dict[str, float | str]:
    out = subprocess.run(
        [sys.executable, __file__, "--worker", str(tree), "--seconds", str(seconds)]
        + ["--ticks", str(ticks)],
        capture_output=True,
        text=True,
        check=True,
        cwd=tree,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _summary(values: list[float]) -> str:
    return f"{statistics.median(values):8.3f} ({min(values):.3f}-{max(values):.3f})"


def compare(baseline: Path, tree: Path, runs: int, seconds: float, ticks: int) -> None:
    """``runs`` alternating pairs of worker processes; prints medians with ranges."""
    trees = {"baseline": baseline, "tree": tree}
    results: dict[str, list[dict[str, float | str]]] = {name: [] for name in trees}
    for run in range(runs):
        for name, path in trees.items():
            results[name].append(_run_worker(path, seconds, ticks))
            print(f"run {run + 1}/{runs} {name}: done", file=sys.stderr)
    load = os.getloadavg()
    cpu = _load("_bench_common", HERE / "_common.py").cpu_model()
    print(
        f"CPU: {cpu}, {os.cpu_count()} cores; load average after: "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    for name, path in trees.items():
        print(f"{name:8s}: {path} (imports {results[name][0]['module']})")
    print(f"{runs} runs each, alternating; median (range)")
    print(f"{'':30s} {'baseline':>24s} {'tree':>24s}")
    for key, label, unit in FIGURES:
        cells = [_summary([float(r[key]) for r in results[name]]) for name in trees]
        print(f"{label + ' (' + unit + ')':30s} {cells[0]:>24s} {cells[1]:>24s}")


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--baseline-tree", type=Path, help="checkout to compare against")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout under test")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated time per figure")
    parser.add_argument("--ticks", type=int, default=2000, help="stepped 1 kHz ticks")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        print(json.dumps(measure(args.worker.resolve(), args.seconds, args.ticks)))
        return 0
    if args.baseline_tree is None:
        parser.error("--baseline-tree is required")
    for path in (args.baseline_tree, args.tree):
        if not (path / "sim" / "sim_follower.py").is_file():
            parser.error(f"{path} is not a checkout of this repository")
    if args.runs < 1 or args.seconds <= 0 or args.ticks < 1:
        parser.error("--runs, --seconds and --ticks must be positive")
    compare(args.baseline_tree.resolve(), args.tree.resolve(), args.runs, args.seconds, args.ticks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
