"""The small ACT preset overfits one episode recorded through the real teleoperation stack."""

from __future__ import annotations

import shutil

import numpy as np

from control.calibration import PANDA_HOME_RAD
from control.recorder import EpisodeRecorder, RecordingConfig
from learning.act.config import preset
from learning.dataset import episode_state
from learning.episode import load_episode
from learning.policy import ACTPolicy
from learning.train import train
from learning.train_config import TrainConfig
from sim.demonstrations import make_loop
from sim.rig import SimRigConfig, build_sim_rig

HOME = np.array(PANDA_HOME_RAD)


def _record_one(out_dir) -> str:
    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    loop = make_loop(rig, "fp", 0.015, 50.0)
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras={"wrist": (24, 32)}), rig.render)
    loop.listeners.append(recorder.on_sample)
    for _ in range(25):
        loop.tick()
    loop.engage()
    recorder.start(out_dir, {"task": "nut_assembly", "controller": "fp", "k_f": 0.015}, episode=0)
    direction = np.array([0.4, 0.3, -0.2, 0.4, 0.3, -0.3, 0.5])
    for k in range(80):  # a smooth reach and back, with the trigger squeezed half-way
        rig.set_hand_target(HOME + np.sin(np.pi * k / 80) * direction, 0.5 * (k > 40))
        loop.tick()
    path = recorder.stop(True)["path"]
    rig.close()
    return path


def test_small_preset_reproduces_a_recorded_episode(tmp_path):
    data = tmp_path / "data"
    path = _record_one(data)
    shutil.copy(path, data / "episode_1.h5")  # its twin is the validation episode
    small = preset("small")
    cfg = TrainConfig(
        data_dir=str(data),
        out_dir=str(tmp_path / "run"),
        **{**small.train_overrides, "steps": 250},
        val_every_steps=50,
        progress_bar=False,
    )
    train(cfg, small.model.replace(inputs="position+force", camera_names=("wrist",)))
    episode = load_episode(path)
    policy = ACTPolicy.load(tmp_path / "run", which="last")
    state = episode_state(episode, policy.config)  # the follower's joints, as in training
    policy.reset()
    predicted = np.stack(
        [
            policy.act(state[t], {"wrist": episode.images["wrist"][t]}, episode.effort[t])
            for t in range(episode.num_steps)
        ]
    )
    error = np.abs(predicted - episode.action)
    motion = np.abs(episode.action[:, :7] - episode.action[0, :7]).max()
    assert motion > 0.3  # the episode really moves
    assert error[:, :7].mean() < 0.1 * motion
    assert error[:, :7].max() < 0.35 * motion
