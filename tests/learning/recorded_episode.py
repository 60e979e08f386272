"""A short teleoperated episode recorded through the real stack, for policy tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.sim.demonstrations import make_loop
from gelloforce.sim.rig import SimRigConfig, build_sim_rig

HOME = np.array(PANDA_HOME_RAD)
#: Direction of the reach (rad per joint at its peak).
REACH = np.array([0.4, 0.3, -0.2, 0.4, 0.3, -0.3, 0.5])


def record_reach_episode(out_dir, ticks: int = 80) -> str:
    """GELLO's hand reaches out from home and back in ``ticks`` ticks (trigger half-way);
    recorded at 50 Hz with a 24x32 wrist camera. Returns the episode's path."""
    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    loop = make_loop(rig, "fp", 0.015, 50.0)
    recorder = EpisodeRecorder(
        50.0, RecordingConfig(cameras={"wrist": (24, 32)}, when_behind="wait"), rig
    )
    loop.listeners.append(recorder.on_sample)
    for _ in range(25):
        loop.tick()
    loop.engage()
    recorder.start(out_dir, {"task": "nut_assembly", "controller": "fp", "k_f": 0.015}, episode=0)
    for k in range(ticks):  # a smooth reach and back, with the trigger squeezed half-way
        rig.set_hand_target(HOME + np.sin(np.pi * k / ticks) * REACH, 0.5 * (k > ticks // 2))
        loop.tick()
    path = recorder.stop(True)["path"]
    recorder.close()
    rig.close()
    return path


def train_small_on_reach(root: Path, steps: int = 250) -> tuple[str, Path]:
    """Record the reach (and its twin, the validation episode) under ``root``/data, train
    the small preset on it with position+force inputs and the wrist camera.

    Returns (the recorded episode's path, the run directory).
    """
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.train import train
    from gelloforce.learning.train_config import TrainConfig

    data = root / "data"
    path = record_reach_episode(data)
    shutil.copy(path, data / "episode_1.hdf5")
    small = preset("small")
    cfg = TrainConfig(
        data_dir=str(data),
        out_dir=str(root / "run"),
        **{**small.train_overrides, "steps": steps},
        val_every_steps=50,
        progress_bar=False,
    )
    train(cfg, small.model.replace(inputs="position+force", camera_names=("wrist",)))
    return path, root / "run"
