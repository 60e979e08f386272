"""The tick while recording: its p99 with two cameras, and the longest gap across a stop.

The real-time 50 Hz loop on the simulated rig (nut assembly, the hand sweeping GELLO),
with two 48x64 cameras, in three designs run in the same process, interleaved
``--runs`` times, each for ``--seconds`` of recording followed by a stop:

  * ``not recording``: the loop alone, the reference;
  * ``in the tick (before)``: the recorder as it was at ``--baseline-rev`` (rendering,
    HDF5 rows and digests in the tick; the stop's finish on the loop thread, as the
    control process ran it), loaded from git;
  * ``writer thread``: today's recorder (control/recorder.py): the tick hands a frame
    snapshot to the writer thread; the stop flips at a tick boundary.

Prints, per design, the medians over runs (with their range) of the tick's p50 and p99
while recording, the longest gap between tick starts across the stop (in periods), and
how long the stop took to answer. Targets (issue 29): p99 within 10 % of not recording,
no gap longer than 2 periods.

    python benchmarks/recording_tick.py [--seconds 60] [--runs 3] [--size 48x64]
"""

from __future__ import annotations

import os

# Before the first `import mujoco`: EGL renders offscreen on a headless machine.
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from tqdm import tqdm

from _common import cpu_model
from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.clock import RealTimeClock
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.sim.rig import SimRigConfig, build_sim_rig

HOME = np.array(PANDA_HOME_RAD)
SWEEP = np.array([1, 0.5, 0, 0.5, 0, 0.5, 1])
#: The commit before the writer thread: its control/recorder.py is the "before" row.
BASELINE_REV = "1391f96"
RATE_HZ = 50.0
AFTER_STOP_S = 2.0


def baseline_recorder(rev: str) -> ModuleType:
    """control/recorder.py as it was at ``rev``, imported under another name."""
    root = Path(__file__).resolve().parent.parent
    source = subprocess.run(
        ["git", "-C", str(root), "show", f"{rev}:control/recorder.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    spec = importlib.util.spec_from_loader("baseline_recorder", loader=None)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["baseline_recorder"] = module
    exec(compile(source, f"{rev}:control/recorder.py", "exec"), module.__dict__)
    return module


def one_run(rig, design: str, seconds: float, cameras, old: ModuleType) -> dict[str, float]:
    rig.reset(0)
    loop = TeleopLoop.for_rig(
        rig, LoopConfig(rate_hz=RATE_HZ, controller="fp", k_f=0.015), clock=RealTimeClock(RATE_HZ)
    )
    recorder: Any = None
    if design == "writer thread":
        recorder = EpisodeRecorder(RATE_HZ, RecordingConfig(cameras=cameras), rig)
    elif design == "in the tick (before)":
        recorder = old.EpisodeRecorder(RATE_HZ, old.RecordingConfig(cameras=cameras), rig.render)
    if recorder is not None:
        loop.listeners.append(recorder.on_sample)
    for _ in range(25):
        loop.tick()
    loop.engage()
    record_ticks = int(seconds * RATE_HZ)
    total = record_ticks + int(AFTER_STOP_S * RATE_HZ)
    starts: list[float] = []
    durations: list[float] = []
    stop_answer: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as out:
        if recorder is not None:
            recorder.start(out, {"task": "benchmark"})

        def stop_from_command_thread() -> None:
            t0 = time.perf_counter()
            if design == "writer thread":
                loop.submit(lambda: recorder.request_stop(True), 60.0).result(60.0)
            else:  # as the control process did: the whole stop on the loop's thread
                loop.submit(lambda: recorder.stop(True), 60.0)
            stop_answer["s"] = time.perf_counter() - t0

        stopper = threading.Thread(target=stop_from_command_thread, daemon=True)
        loop.clock.start()
        try:
            for k in range(total):
                rig.set_hand_target(HOME + 0.3 * np.sin(2 * np.pi * k / 250) * SWEEP, 0.0)
                t0 = time.perf_counter()
                loop.tick()
                starts.append(t0)
                durations.append(time.perf_counter() - t0)
                if k == record_ticks and recorder is not None:
                    stopper.start()
                loop.clock.wait()
        finally:
            loop.clock.stop()
        if recorder is not None:
            stopper.join(timeout=120)
            if hasattr(recorder, "close"):
                recorder.close()
    recording = np.array(durations[:record_ticks]) * 1e3
    gaps = np.diff(starts[record_ticks - 5 :]) * RATE_HZ
    return {
        "p50_ms": float(np.percentile(recording, 50)),
        "p99_ms": float(np.percentile(recording, 99)),
        "gap_periods": float(gaps.max()),
        "stop_s": stop_answer.get("s", float("nan")),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=60.0, help="recording per run")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", default="48x64", help="camera image HxW")
    parser.add_argument("--baseline-rev", default=BASELINE_REV)
    args = parser.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    cameras = {"wrist": (h, w), "scene": (h, w)}
    old = baseline_recorder(args.baseline_rev)
    rig = build_sim_rig(SimRigConfig(task="nut_assembly"))
    designs = ["not recording", "in the tick (before)", "writer thread"]
    results: dict[str, list[dict[str, float]]] = {d: [] for d in designs}
    runs = [(r, d) for r in range(args.runs) for d in designs]  # interleaved
    for _, design in tqdm(runs, desc="recording runs", unit="run"):
        results[design].append(one_run(rig, design, args.seconds, cameras, old))
    rig.close()
    print(f"CPU: {cpu_model()}; load average {os.getloadavg()[0]:.2f} at the end")
    print(
        f"real-time loop at {RATE_HZ:g} Hz, two {h}x{w} cameras, {args.seconds:g} s recorded "
        f"then a stop, {args.runs} interleaved runs (median [min, max])"
    )
    fmt: Callable[[list[float]], str] = lambda v: (  # noqa: E731
        f"{np.median(v):7.3f} [{min(v):.3f}, {max(v):.3f}]"
    )
    print(f"  {'design':22s} {'tick p50 ms':24s} {'tick p99 ms':24s} {'gap periods':24s} stop s")
    for design in designs:
        rows = results[design]
        cols = [fmt([r[k] for r in rows]) for k in ("p50_ms", "p99_ms", "gap_periods")]
        stop = "-" if design == "not recording" else fmt([r["stop_s"] for r in rows])
        print(f"  {design:22s} {cols[0]:24s} {cols[1]:24s} {cols[2]:24s} {stop}")
    base = np.median([r["p99_ms"] for r in results["not recording"]])
    for design in designs[1:]:
        p99 = np.median([r["p99_ms"] for r in results[design]])
        print(f"  {design}: tick p99 {p99 / base:.2f}x of not recording")


if __name__ == "__main__":
    main()
