"""Print the wall time of one tiny experiment on the local backend and on Ray with 1 and
2 worker nodes on this machine, and the scheduling overhead per stage on Ray.

Usage: python benchmarks/experiment_scaling.py [--tasks nut_assembly,door_opening]
       [--episodes 2] [--steps 50] [--rollouts 1] [--max-seconds 2] [--out DIR]

All four runs happen in this one call, on the same machine, in this order: the local
backend (one process, one thread), the local backend with ``--parallel-runs 2`` (two
legs at once, one thread each), then a Ray cluster on 127.0.0.1 with a head of no CPUs
and one one-CPU worker node, then the same with two. The clusters are started
and killed by the script (``ray start``, ports picked free). Overhead is, per stage,
the time from its inputs existing to its result reaching the driver minus the stage's
own work: queueing for a CPU, a worker's start-up and imports, copying inputs and
outputs through the storage root. Timings depend on what else loads the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

from _ray_cluster import local_ray_cluster


def experiment_argv(args: argparse.Namespace, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "gelloforce.app.cli",
        "experiment",
        f"--tasks={args.tasks}",
        f"--inputs={args.inputs}",
        "--seeds=1",
        f"--rollouts={args.rollouts}",
        f"--episodes={args.episodes}",
        f"--steps={args.steps}",
        "--cameras=wrist:24x32",
        f"--max-seconds={args.max_seconds}",
        "--workers=1",
        f"--out={out}",
        "--no-progress-bar",
    ]


def run(argv: list[str], env: dict[str, str], log: Path) -> float:
    start = time.perf_counter()
    with log.open("wb") as fh:
        code = subprocess.call(argv, env=env, stdout=fh, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"{argv[4:]} failed ({code}); see {log}:\n{log.read_text()[-3000:]}")
    return wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="nut_assembly,door_opening")
    parser.add_argument("--inputs", default="position,position+force")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--rollouts", type=int, default=1)
    parser.add_argument("--max-seconds", type=float, default=2.0)
    parser.add_argument("--out", help="keep the runs here (default: a temporary folder)")
    args = parser.parse_args()
    if args.episodes < 2 or args.steps < 1 or args.rollouts < 1 or args.max_seconds <= 0:
        parser.error("--episodes >= 2, --steps >= 1, --rollouts >= 1 and --max-seconds > 0")

    root = Path(args.out or tempfile.mkdtemp(prefix="gelloforce-scaling-"))
    root.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    walls: dict[str, float] = {}
    outs: dict[str, Path] = {"local": root / "local", "local, 2 processes": root / "local2"}
    overheads: dict[str, dict[str, float]] = {}
    walls["local"] = run(experiment_argv(args, outs["local"]), env, root / "local.log")
    # The local backend's own parallelism on this machine's cores: what Ray must beat here.
    walls["local, 2 processes"] = run(
        [*experiment_argv(args, outs["local, 2 processes"]), "--parallel-runs=2"],
        env,
        root / "local2.log",
    )
    for workers in (1, 2):
        name = f"ray, {workers} worker(s)"
        outs[name] = out = root / f"ray{workers}"
        # The head takes no stage: the workers alone set the parallelism.
        with local_ray_cluster(head_cpus=0, worker_cpus=(1,) * workers) as cluster:
            argv = [
                *experiment_argv(args, out),
                "--backend=ray",
                f"--ray-address={cluster.address}",
            ]
            walls[name] = run(
                argv, {**cluster.env, "OMP_NUM_THREADS": "1"}, root / f"ray{workers}.log"
            )
        overheads[name] = json.loads((out / "experiment_results.json").read_text())[
            "stage_overhead_s"
        ]

    print(
        f"experiment: {args.tasks} x {args.inputs}, 1 seed, {args.episodes} demos, "
        f"{args.steps} steps, {args.rollouts} rollout(s) of {args.max_seconds} s; runs in {root}"
    )
    reference = (outs["local"] / "table1.csv").read_text()
    print(f"{'backend':<22}{'wall s':>10}  Table I")
    for name, wall in walls.items():
        same = (outs[name] / "table1.csv").read_text() == reference
        print(f"{name:<22}{wall:>10.1f}  {'same as local' if same else 'DIFFERENT from local'}")
    print("\nscheduling overhead per stage on Ray (s): median, max, by kind")
    for name, by_stage in overheads.items():
        for kind in ("record", "train", "eval"):
            values = [v for k, v in by_stage.items() if k.startswith(kind + "/")]
            if values:
                print(
                    f"{name:<22}{kind:<8}{statistics.median(values):>8.2f}{max(values):>8.2f}"
                    f"  ({len(values)} stages)"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
