"""Tests for learning/policy.py: overfitting one episode, the force input, execution modes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gelloforce.episode import load_episode
from gelloforce.episode.synthetic import write_synthetic_episode
from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.dataset import episode_state
from gelloforce.learning.policy import ACTPolicy
from gelloforce.learning.train import train
from gelloforce.learning.train_config import TrainConfig


def rollout(policy: ACTPolicy, episode) -> np.ndarray:
    """Teacher-forced: the recorded state the policy was trained on, step by step."""
    state = episode_state(episode, policy.config)
    policy.reset()
    return np.stack(
        [
            policy.act(state[t], {"top": episode.images["top"][t]}, episode.effort[t])
            for t in range(episode.num_steps)
        ]
    )


def test_small_preset_overfits_one_episode(tmp_path: Path) -> None:
    data = tmp_path / "data"
    # Two copies of the same demonstration: one trains, its twin validates.
    for index in range(2):
        write_synthetic_episode(data, index, num_steps=40, image_hw=(24, 32), seed=7)
    small = preset("small")
    cfg = TrainConfig(
        data_dir=str(data),
        out_dir=str(tmp_path / "run"),
        **{**small.train_overrides, "steps": 160},
        val_every_steps=40,
        progress_bar=False,
    )
    train(cfg, small.model.replace(inputs="position+force"))
    episode = load_episode(data / "episode_0.hdf5")
    amplitude = np.abs(episode.action).mean()
    for execution in ("temporal_ensembling", "chunk"):
        policy = ACTPolicy.load(tmp_path / "run", which="last", execution=execution)
        error = np.abs(rollout(policy, episode) - episode.action)
        assert error.mean() < 0.1 * amplitude, execution
        assert error.max() < 0.15, execution
    assert ACTPolicy.load(tmp_path / "run").execution == "temporal_ensembling"  # best file


def untrained_policy(inputs: str) -> ACTPolicy:
    torch.manual_seed(0)
    config = preset("small").model.replace(inputs=inputs, camera_names=("top", "wrist"))
    rng = np.random.default_rng(0)
    stats = NormStats.from_arrays(
        {
            "qpos": [rng.normal(size=(20, 8))],
            "effort": [rng.normal(size=(20, 7))],
            "action": [rng.normal(size=(20, 8))],
        }
    )
    return ACTPolicy(ACTModel(config), stats)


IMAGES = {"top": np.zeros((24, 32, 3), np.uint8), "wrist": np.full((24, 32, 3), 90, np.uint8)}


def test_effort_reaches_the_model_only_under_position_force() -> None:
    qpos = np.linspace(-0.5, 0.5, 8)
    tau = np.linspace(-2.0, 2.0, 7)
    forceful = untrained_policy("position+force")
    a = forceful.predict_chunk(qpos, IMAGES, tau)
    b = forceful.predict_chunk(qpos, IMAGES, tau + 5.0)
    assert a.shape == (forceful.config.chunk_size, 8)
    assert np.abs(a - b).max() > 1e-4
    np.testing.assert_array_equal(a, forceful.predict_chunk(qpos, IMAGES, np.r_[tau, 0.0]))
    with pytest.raises(ValueError, match="effort"):
        forceful.act(qpos, IMAGES, None)
    blind = untrained_policy("position")
    np.testing.assert_array_equal(
        blind.predict_chunk(qpos, IMAGES, tau), blind.predict_chunk(qpos, IMAGES, tau + 5.0)
    )
    assert blind.act(qpos, IMAGES).shape == (8,)  # effort may be omitted


def test_act_validates_inputs_and_first_step_is_the_chunk_head() -> None:
    policy = untrained_policy("position")
    qpos = np.zeros(8)
    with pytest.raises(ValueError, match="qpos"):
        policy.act(np.zeros(7), IMAGES)
    with pytest.raises(ValueError, match="missing camera"):
        policy.act(qpos, {"top": IMAGES["top"]})
    with pytest.raises(ValueError, match="uint8"):
        policy.act(qpos, {**IMAGES, "top": IMAGES["top"].astype(np.float32)})
    policy.reset()
    np.testing.assert_allclose(policy.act(qpos, IMAGES), policy.predict_chunk(qpos, IMAGES)[0])
    with pytest.raises(ValueError, match="execution"):
        ACTPolicy(policy.model, policy.stats, execution="replay")
