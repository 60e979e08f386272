"""The small ACT preset overfits one episode recorded through the real teleoperation stack."""

from __future__ import annotations

import numpy as np

from gelloforce.episode import load_episode
from gelloforce.learning.dataset import episode_state
from gelloforce.learning.policy import ACTPolicy
from tests.learning.recorded_episode import train_small_on_reach


def test_small_preset_reproduces_a_recorded_episode(tmp_path):
    path, run = train_small_on_reach(tmp_path)
    episode = load_episode(path)
    policy = ACTPolicy.load(run, which="last")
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
