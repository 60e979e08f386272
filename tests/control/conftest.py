"""Fixtures for loop tests: the simulated rig, optionally with a fixed block to press on."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.loop import LoopConfig, TeleopLoop

HOME = np.array(PANDA_HOME_RAD)
#: A block whose top is 2 cm below the fingertips in the home pose.
BLOCK = {"pos": (0.31, 0.0, 1.165), "size": (0.1, 0.1, 0.05)}


def make_loop(rig, **config) -> TeleopLoop:
    return TeleopLoop.for_rig(rig, LoopConfig(**config))


def press_target(rig, depth_m: float = 0.06) -> np.ndarray:
    """Hand target that moves the fingertips ``depth_m`` straight down from home."""
    jac = rig.follower.nominal_dynamics.jacobian(HOME)[:3]
    return HOME + np.linalg.pinv(jac) @ np.array([0.0, 0.0, -depth_m])


@pytest.fixture(scope="module")
def block_rig():
    from gelloforce.sim.panda_scene import add_fixed_block
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None, scene_extras=(partial(add_fixed_block, **BLOCK),)))
    yield rig
    rig.close()


@pytest.fixture
def rig(block_rig):
    block_rig.reset(0)
    return block_rig


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn_control(*extra: str):
    """Start `gelloforce control --sim` on fresh ports; returns (process, endpoints).

    Waits for its "control ready" line, so the caller can talk to it at once. The
    endpoints carry the key directory the process wrote (in a temporary data directory
    unless ``--data-dir`` is given), so a ``ControlClient`` on them is admitted.
    """
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from gelloforce.control.ipc import ControlEndpoints

    if "--data-dir" in extra:
        data_dir = extra[list(extra).index("--data-dir") + 1]
    else:
        data_dir = tempfile.mkdtemp(prefix="gf-control-")
        extra = (*extra, "--data-dir", data_dir)
    ep = ControlEndpoints(
        f"tcp://127.0.0.1:{free_port()}",
        f"tcp://127.0.0.1:{free_port()}",
        keys_dir=str(Path(data_dir) / "control_keys"),
    )
    cmd = [sys.executable, "-m", "gelloforce.app.cli", "control", "--sim", "--task", "nut_assembly"]
    cmd += ["--command", ep.command, "--telemetry", ep.telemetry, *extra]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    line = proc.stdout.readline()
    if not line.startswith("control ready"):
        proc.kill()
        raise RuntimeError(line + proc.stdout.read())
    return proc, ep


@pytest.fixture(scope="module")
def fsim_python():
    """The interpreter of franka-sim's own venv (built if missing), or skip with why."""
    from tests.control.follower.franka_sim_server import franka_sim_python

    python, why = franka_sim_python()
    if python is None:
        pytest.skip(why)
    return python
