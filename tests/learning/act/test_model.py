"""Tests for learning/act/model.py: shapes, the force path, the loss mask."""

from __future__ import annotations

import pytest
import torch

from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel, act_loss

SMALL = preset("small").model.replace(camera_names=("top", "wrist"))


def inputs(batch: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    k = SMALL.chunk_size
    return {
        "qpos": torch.randn(batch, 8, generator=g),
        "images": torch.rand(batch, 2, 3, 24, 32, generator=g),
        "effort": torch.randn(batch, 7, generator=g),
        "actions": torch.randn(batch, k, 8, generator=g),
        "is_pad": torch.zeros(batch, k, dtype=torch.bool),
    }


def build(**changes) -> ACTModel:
    torch.manual_seed(0)
    return ACTModel(SMALL.replace(**changes)).eval()


@pytest.mark.parametrize("force_mode", ["token", "concat"])
def test_effort_changes_the_output_only_with_force_inputs(force_mode: str) -> None:
    x = inputs()
    other_effort = x["effort"] + 3.0
    with torch.no_grad():
        model = build(inputs="position+force", force_mode=force_mode)
        a = model(x["qpos"], x["images"], x["effort"]).actions
        b = model(x["qpos"], x["images"], other_effort).actions
        assert a.shape == (2, SMALL.chunk_size, 8)
        assert (a - b).abs().max() > 1e-4
        blind = build(inputs="position", force_mode=force_mode)
        c = blind(x["qpos"], x["images"], x["effort"]).actions
        d = blind(x["qpos"], x["images"], other_effort).actions
        torch.testing.assert_close(c, d, rtol=0, atol=0)
    with pytest.raises(ValueError, match="pass effort"):
        model(x["qpos"], x["images"], None)


def test_force_token_is_its_own_encoder_token() -> None:
    assert build(inputs="position+force", force_mode="token").num_extra_tokens == 3
    assert build(inputs="position+force", force_mode="concat").num_extra_tokens == 2
    assert build(inputs="position").num_extra_tokens == 2
    assert len(build().decoder.layers) == SMALL.decoder_layers


def test_training_forward_gives_latent_and_masked_loss() -> None:
    model = build()
    model.train()
    x = inputs()
    out = model(x["qpos"], x["images"], x["effort"], x["actions"], x["is_pad"])
    assert out.mu is not None and out.mu.shape == (2, SMALL.latent_dim)
    losses = act_loss(out, x["actions"], x["is_pad"], SMALL.kl_weight)
    expected = losses["l1"].item() + SMALL.kl_weight * losses["kl"].item()
    assert losses["loss"].item() == pytest.approx(expected)
    losses["loss"].backward()
    assert model.backbone.body[0].weight.grad is not None
    # Padded entries do not count: garbage there leaves the loss unchanged.
    pad = torch.zeros_like(x["is_pad"])
    pad[:, -3:] = True
    garbage = x["actions"].clone()
    garbage[:, -3:] = 1e6
    fixed = out.actions.detach()
    from gelloforce.learning.act.model import ACTOutput

    l_a = act_loss(ACTOutput(fixed, None, None), x["actions"], pad, 1.0)["l1"]
    l_b = act_loss(ACTOutput(fixed, None, None), garbage, pad, 1.0)["l1"]
    assert float(l_a) == pytest.approx(float(l_b))
