"""The small ACT preset overfits one episode recorded through the real teleoperation stack."""

from __future__ import annotations

import shutil

import numpy as np

from learning.act.config import preset
from learning.dataset import episode_state
from learning.episode import load_episode
from learning.policy import ACTPolicy
from learning.train import train
from learning.train_config import TrainConfig
from tests.learning.recorded_episode import record_reach_episode


def test_small_preset_reproduces_a_recorded_episode(tmp_path):
    data = tmp_path / "data"
    path = record_reach_episode(data)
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
