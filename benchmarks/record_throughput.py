"""Recording throughput: simulated seconds recorded per wall-clock second.

Runs the full stack (virtual GELLO on the SDK, FP loop at 50 Hz, MuJoCo Panda with the
nut-assembly scene, recorder writing HDF5) under the stepped clock while the simulated
hand sweeps GELLO through a smooth motion, without cameras and with two cameras, and
prints the ratio of simulated to wall time for each (higher is faster than real time).

    python benchmarks/record_throughput.py [--seconds 10] [--size 96x128]
"""

from __future__ import annotations

import os

# Before the first `import mujoco`: EGL renders offscreen on a headless machine.
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import tempfile
import time

import numpy as np

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.sim.demonstrations import make_loop
from gelloforce.sim.rig import SimRigConfig, build_sim_rig

HOME = np.array(PANDA_HOME_RAD)


def run(rig, seconds: float, cameras: dict[str, tuple[int, int]], in_tick: bool = False) -> float:
    """Simulated s per wall s; ``in_tick`` renders in the tick (a plain callable) instead
    of from snapshots on the writer thread."""
    rig.reset(0)
    loop = make_loop(rig, "fp", 0.015, 50.0)
    frames = rig.render if in_tick else rig
    config = RecordingConfig(cameras=cameras, when_behind="wait")
    recorder = EpisodeRecorder(50.0, config, frames)
    loop.listeners.append(recorder.on_sample)
    for _ in range(25):
        loop.tick()
    loop.engage()
    with tempfile.TemporaryDirectory() as out:
        recorder.start(out, {"task": "benchmark"})
        ticks = int(seconds * 50)
        t0 = time.perf_counter()
        for k in range(ticks):
            rig.set_hand_target(
                HOME + 0.3 * np.sin(2 * np.pi * k / 250) * np.array([1, 0.5, 0, 0.5, 0, 0.5, 1]),
                0.0,
            )
            loop.tick()
        recorder.stop(True)
        wall = time.perf_counter() - t0
    recorder.close()
    return seconds / wall


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--size", default="96x128", help="camera image HxW")
    args = parser.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    rig = build_sim_rig(SimRigConfig(task="nut_assembly"))
    without = run(rig, args.seconds, {})
    cams = {"wrist": (h, w), "scene": (h, w)}
    in_tick = run(rig, args.seconds, cams, in_tick=True)
    with_cams = run(rig, args.seconds, cams)
    print(f"recording at 50 Hz, stepped clock, {args.seconds:g} simulated seconds each")
    print(f"  no cameras                      : {without:5.2f} simulated s per wall s")
    print(f"  wrist+scene {h}x{w}, in the tick  : {in_tick:5.2f} simulated s per wall s")
    print(f"  wrist+scene {h}x{w}, writer thread: {with_cams:5.2f} simulated s per wall s")
    print(f"  cost of the cameras             : {without / with_cams:.1f}x slower")
    rig.close()


if __name__ == "__main__":
    main()
