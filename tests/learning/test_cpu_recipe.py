"""The from-scratch CPU recipe: GroupNorm backbone, random shifts, the contiguous data
path, the diagnostic (env_state) learner, and receding-horizon execution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from gelloforce.episode import list_episodes
from gelloforce.learning.act.backbone import ResNet18Backbone, resolve_norm
from gelloforce.learning.act.config import ACTConfig, preset
from gelloforce.learning.act.ensembling import ChunkExecutor, TemporalEnsembler, make_scheduler
from gelloforce.learning.act.model import ACTModel
from gelloforce.learning.augment import random_shift
from gelloforce.learning.dataset import ChunkDataset, compute_stats
from gelloforce.learning.policy import ACTPolicy
from gelloforce.learning.train import train
from gelloforce.learning.train_config import TrainConfig


def _no_weights(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))


def test_groupnorm_is_used_when_no_weights_are_given(monkeypatch, tmp_path) -> None:
    _no_weights(monkeypatch, tmp_path)
    assert resolve_norm("auto") == "group"
    backbone = ResNet18Backbone(stages=2, norm="auto")
    norms = [m for m in backbone.modules() if isinstance(m, nn.GroupNorm)]
    assert backbone.norm == "group" and len(norms) == 1 + 2 * 2 * 2 + 1  # stem, 2 stages, ds
    assert all(p.requires_grad for m in norms for p in m.parameters())
    # Per image: a batch computes what each image computes alone (deployment == training).
    backbone.eval()
    images = torch.rand(3, 3, 24, 32)
    torch.testing.assert_close(backbone(images)[1:2], backbone(images[1:2]))


def test_frozen_batch_norm_with_imagenet_weights(monkeypatch, tmp_path) -> None:
    from torchvision.models import resnet18

    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    checkpoints = tmp_path / "hub" / "checkpoints"
    checkpoints.mkdir(parents=True)
    torch.save(resnet18(weights=None).state_dict(), checkpoints / "resnet18-x.pth")
    assert resolve_norm("auto") == "frozen_bn"


def test_training_records_the_resolved_norm(monkeypatch, tmp_path, synthetic_dataset) -> None:
    _no_weights(monkeypatch, tmp_path)
    small = preset("small")
    cfg = small.model.replace(inputs="position", camera_names=("top",), chunk_size=10)
    assert cfg.backbone_norm == "auto"
    run = tmp_path / "run"
    train(
        TrainConfig(
            data_dir=str(synthetic_dataset),
            out_dir=str(run),
            steps=3,
            val_every_steps=3,
            progress_bar=False,
            augment_shift_px=2,
        ),
        cfg,
    )
    policy = ACTPolicy.load(run)
    assert policy.config.backbone_norm == "group"
    assert policy.model.backbone is not None and policy.model.backbone.norm == "group"


def test_random_shift_moves_whole_images_by_whole_pixels() -> None:
    torch.manual_seed(0)
    images = torch.rand(4, 2, 3, 12, 16)
    assert random_shift(images, 0) is images
    shifted = random_shift(images, 3)
    assert shifted.shape == images.shape
    pad = torch.nn.functional.pad(images.flatten(0, 1), (3, 3, 3, 3), mode="replicate")
    for n, out in enumerate(shifted.flatten(0, 1)):
        matches = [
            (dy, dx)
            for dy in range(7)
            for dx in range(7)
            if torch.equal(pad[n, :, dy : dy + 12, dx : dx + 16], out)
        ]
        assert matches, f"image {n} is not a crop of its padded self"
    # Some images really moved.
    assert not torch.equal(shifted, images)


def test_contiguous_batches_equal_the_per_sample_reference(synthetic_dataset) -> None:
    cfg = ACTConfig(camera_names=("top",), chunk_size=16, env_state_dim=3)
    episodes = list_episodes(synthetic_dataset)
    data = ChunkDataset(episodes, cfg, compute_stats(episodes, cfg))
    indices = torch.tensor([0, 5, 39, 40, len(data) - 1, len(data) - 3, 17])
    fast = data.batch(indices, torch.device("cpu"))
    slow = data.batch_per_sample(indices, torch.device("cpu"))
    assert set(fast) == set(slow) == {"qpos", "effort", "actions", "is_pad", "images", "env_state"}
    for key in fast:
        assert fast[key].dtype == slow[key].dtype, key
        torch.testing.assert_close(fast[key], slow[key], rtol=0, atol=1e-6, msg=key)
    assert fast["is_pad"][4].sum() == 15  # the last step: one real action, 15 padded


def test_diagnostic_learner_reads_env_state_instead_of_images(synthetic_dataset, tmp_path):
    cfg = preset("small").model.replace(
        inputs="position", camera_names=(), env_state_dim=3, chunk_size=10
    )
    model = ACTModel(cfg)
    assert model.backbone is None and model.backbone_parameters() == []
    run = tmp_path / "state_run"
    train(
        TrainConfig(
            data_dir=str(synthetic_dataset),
            out_dir=str(run),
            steps=4,
            val_every_steps=2,
            progress_bar=False,
        ),
        cfg,
    )
    policy = ACTPolicy.load(run)
    action = policy.act(np.zeros(8), {}, None, env_state=np.array([1.0, 0.0, 0.4]))
    assert action.shape == (8,) and np.all(np.isfinite(action))
    with pytest.raises(ValueError, match="env_state"):
        policy.reset()
        policy.act(np.zeros(8), {}, None)


def _chunk(t0: int, k: int) -> np.ndarray:
    """Chunk queried at t0: entry j predicts step t0 + j as 100 * t0 + (t0 + j)."""
    return np.array([[100.0 * t0 + t0 + j] for j in range(k)])


def test_receding_horizon_queries_every_n_steps_and_plays_each_chunk_head() -> None:
    k, n = 10, 3
    scheduler = make_scheduler("receding_horizon", k, query_period=n)
    assert isinstance(scheduler, ChunkExecutor)
    queried = []
    for t in range(12):
        if scheduler.needs_query():
            queried.append(t)
            scheduler.add_chunk(_chunk(t, k))
        action = scheduler.step()
        t0 = queried[-1]
        assert action[0] == 100.0 * t0 + t  # the chunk's entry for this very step
    assert queried == [0, 3, 6, 9]
    assert make_scheduler("receding_horizon", 50).query_period == 10
    with pytest.raises(ValueError):
        make_scheduler("receding_horizon", 10, query_period=11)


@pytest.mark.parametrize("decay", [0.0, 0.1, 2.0])
def test_ensembling_decay_is_tunable(decay: float) -> None:
    k = 5
    scheduler = make_scheduler("temporal_ensembling", k, decay=decay)
    assert isinstance(scheduler, TemporalEnsembler) and scheduler.decay == decay
    for t in range(8):
        scheduler.add_chunk(_chunk(t, k))
        action = scheduler.step()
    t0s = np.arange(8 - k, 8)  # the chunks covering step 7, oldest first
    weights = np.exp(-decay * np.arange(k))
    expected = (weights / weights.sum()) @ (100.0 * t0s + 7)
    assert action[0] == pytest.approx(expected)
    with pytest.raises(ValueError, match="execution"):
        make_scheduler("nope", k)


def test_a_rollout_is_done_only_once_the_policy_lets_go() -> None:
    """A nut seated on the peg while the policy still squeezes the trigger is not done:
    the rollout goes on so the policy can release it (ending there failed rollouts that
    would have succeeded)."""
    from types import SimpleNamespace

    from gelloforce.learning.evaluate import PolicyOperator
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    class Holding:
        config = SimpleNamespace(state_source="follower", env_state_dim=0)
        camera_names: tuple[str, ...] = ()
        trigger = 1.0

        def reset(self) -> None:
            pass

        def act(self, qpos, images, effort, env_state=None):
            return np.append(np.zeros(7), self.trigger)

    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    try:
        task, model, data = rig.task, rig.follower.model, rig.follower.data
        peg = task.targets(model, data)["peg_top"][:2]
        task.place_nut(model, data, np.array([*peg, task.table_top_z + 0.01]), 0.0)
        policy = Holding()
        operator = PolicyOperator(policy, {})
        sample = SimpleNamespace(q_follower=np.zeros(7), gripper_follower=0.0, tau_ext=np.zeros(7))
        assert not operator.act(sample, rig).done
        policy.trigger = 0.0
        assert operator.act(sample, rig).done
    finally:
        rig.close()


@pytest.mark.parametrize(("steps", "warmup"), [(100, 5), (6000, 300), (12000, 600), (2, 0)])
def test_the_warm_up_scales_with_the_steps_asked_for(tmp_path, steps, warmup) -> None:
    """`gelloforce train --preset cpu --steps 100` used to fail: the preset's 300 warm-up
    steps were kept for a 100-step run (issue 30, item 17)."""
    overrides = preset("cpu").overrides_for(steps)
    assert overrides["steps"] == steps and overrides["warmup_steps"] == warmup
    TrainConfig(data_dir=str(tmp_path), out_dir=str(tmp_path / "run"), **overrides)
    assert preset("cpu").overrides_for(None) == preset("cpu").train_overrides
