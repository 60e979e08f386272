"""Tests for learning/act/frozen_bn.py: frozen batch norms folded into their convolutions
compute torchvision's ResNet18 (forward and gradients) with torchvision's state dict."""

from __future__ import annotations

import copy

import pytest
import torch
from torchvision.models import resnet18
from torchvision.ops.misc import FrozenBatchNorm2d

from gelloforce.learning.act.backbone import ResNet18Backbone
from gelloforce.learning.act.frozen_bn import (
    ConvFrozenBN,
    FoldedFrozenBatchNorm2d,
    fold_frozen_batch_norms,
)


def _resnet_with_statistics(seed: int = 0) -> torch.nn.Module:
    """torchvision's ResNet18 with frozen norms whose statistics are not the identity
    (random mean, variance and affine terms, as ImageNet weights have)."""
    torch.manual_seed(seed)
    net = resnet18(weights=None, norm_layer=FrozenBatchNorm2d)
    generator = torch.Generator().manual_seed(seed + 1)
    for module in net.modules():
        if isinstance(module, FrozenBatchNorm2d):
            channels = module.weight.shape[0]
            module.weight.copy_(1.0 + 0.3 * torch.randn(channels, generator=generator))
            module.bias.copy_(0.2 * torch.randn(channels, generator=generator))
            module.running_mean.copy_(0.5 * torch.randn(channels, generator=generator))
            module.running_var.copy_(0.5 + torch.rand(channels, generator=generator))
    return net


def test_the_folded_network_computes_the_same_features_and_gradients() -> None:
    """In float64, where rounding cannot hide a difference: the same function, and the
    same gradient for every parameter (the convolutions' weights are what is trained)."""
    plain = _resnet_with_statistics().double()
    folded = copy.deepcopy(plain)
    assert fold_frozen_batch_norms(folded) == 20  # stem 1, 8 blocks x 2, 3 downsamples
    images = torch.rand(2, 3, 64, 96, generator=torch.Generator().manual_seed(7)).double()
    out_plain, out_folded = plain(images), folded(images)
    torch.testing.assert_close(out_folded, out_plain, rtol=1e-12, atol=1e-12)
    out_plain.square().sum().backward()
    out_folded.square().sum().backward()
    for (name, a), (_, b) in zip(plain.named_parameters(), folded.named_parameters(), strict=True):
        assert a.grad is not None and b.grad is not None, name
        scale = float(a.grad.abs().max())
        torch.testing.assert_close(b.grad, a.grad, rtol=0, atol=1e-12 * scale, msg=name)


def test_the_state_dict_is_torchvisions_and_loads_both_ways() -> None:
    plain = _resnet_with_statistics()
    folded = copy.deepcopy(plain)
    fold_frozen_batch_norms(folded)
    assert list(folded.state_dict()) == list(plain.state_dict())
    other = _resnet_with_statistics(seed=3)
    folded.load_state_dict(other.state_dict())  # ImageNet-style weights load unchanged
    images = torch.rand(1, 3, 32, 32)
    torch.testing.assert_close(folded(images), other(images), rtol=1e-4, atol=1e-5)
    fresh = resnet18(weights=None, norm_layer=FrozenBatchNorm2d)
    fresh.load_state_dict(folded.state_dict())  # and a folded model's checkpoint loads back


def test_the_fold_survives_a_copy_and_a_move() -> None:
    """deepcopy (the bf16 inference copy) and .to() keep each convolution on its own norm."""
    net = _resnet_with_statistics()
    fold_frozen_batch_norms(net)
    copied = copy.deepcopy(net).to(torch.float64)
    for conv in (m for m in copied.modules() if isinstance(m, ConvFrozenBN)):
        assert any(conv.norm is m for m in copied.modules())
        assert conv.norm.running_var.dtype == torch.float64
    images = torch.rand(1, 3, 32, 32, dtype=torch.float64)
    assert torch.isfinite(copied(images)).all()


def test_a_layout_it_does_not_know_is_refused() -> None:
    net = resnet18(weights=None)  # trainable BatchNorm2d: folding would change training
    with pytest.raises(TypeError, match="FrozenBatchNorm2d"):
        fold_frozen_batch_norms(net)


def test_the_backbone_folds_only_frozen_norms() -> None:
    frozen = ResNet18Backbone(stages=2, norm="frozen_bn")
    assert any(isinstance(m, FoldedFrozenBatchNorm2d) for m in frozen.modules())
    group = ResNet18Backbone(stages=2, norm="group")
    assert not any(isinstance(m, ConvFrozenBN) for m in group.modules())


def test_a_frozen_norm_policy_queries_in_channels_last_with_the_same_answer() -> None:
    import numpy as np

    from gelloforce.learning.act.config import preset
    from gelloforce.learning.act.model import ACTModel
    from gelloforce.learning.act.normalization import NormStats
    from gelloforce.learning.policy import ACTPolicy

    config = preset("small").model.replace(
        inputs="position+force", camera_names=("top",), backbone_norm="frozen_bn"
    )
    torch.manual_seed(0)
    model = ACTModel(config)
    reference = copy.deepcopy(model).eval()
    rng = np.random.default_rng(0)
    stats = NormStats.from_arrays(
        {
            "qpos": [rng.normal(size=(10, config.state_dim))],
            "effort": [rng.normal(size=(10, config.effort_dim))],
            "action": [rng.normal(size=(10, config.action_dim))],
        }
    )
    policy = ACTPolicy(model, stats, precision="fp32")
    assert model.backbone is not None
    assert model.backbone.body[0].weight.is_contiguous(memory_format=torch.channels_last)
    qpos, effort = rng.normal(size=config.state_dim), rng.normal(size=config.effort_dim)
    frame = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    chunk = policy.predict_chunk(qpos, {"top": frame}, effort)
    with torch.no_grad():
        out = reference(
            torch.tensor(stats.normalize("qpos", qpos), dtype=torch.float32)[None],
            torch.from_numpy(frame).permute(2, 0, 1).float()[None, None] / 255.0,
            torch.tensor(stats.normalize("effort", effort), dtype=torch.float32)[None],
        )
    expected = stats.denormalize("action", out.actions[0].double().numpy())
    np.testing.assert_allclose(chunk, expected, rtol=1e-4, atol=1e-5 * np.abs(expected).max())
