"""The model's state comes from the source its config names (follower by default)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gelloforce.episode import load_episode
from gelloforce.episode.synthetic import write_synthetic_episode
from gelloforce.learning.act.config import preset
from gelloforce.learning.dataset import ChunkDataset, compute_stats, episode_state


@pytest.mark.parametrize("source", ["follower", "leader"])
def test_batches_and_statistics_read_the_configured_joints(tmp_path: Path, source: str) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=30, image_hw=(24, 32), seed=3)
    cfg = preset("small").model.replace(camera_names=("top",), state_source=source)
    episode = load_episode(path, load_images=False)
    expected = episode.follower_qpos if source == "follower" else episode.qpos
    assert not np.allclose(episode.follower_qpos, episode.qpos)  # they differ here
    np.testing.assert_array_equal(episode_state(episode, cfg), expected)

    stats = compute_stats([path], cfg)
    np.testing.assert_allclose(stats.mean["qpos"], expected.mean(axis=0), rtol=1e-5, atol=1e-6)
    data = ChunkDataset([path], cfg, stats)
    try:
        batch = data.batch([0, 5], torch.device("cpu"))
    finally:
        data.close()
    index = [data.index[0], data.index[5]]
    raw = np.stack([expected[t] for _, t in index])
    np.testing.assert_allclose(
        batch["qpos"].numpy(), stats.normalize("qpos", raw), rtol=1e-5, atol=1e-5
    )
