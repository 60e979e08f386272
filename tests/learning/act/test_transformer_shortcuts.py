"""The transformer's two shortcuts compute what the full layers compute (the CVAE
encoder's CLS-only last layer; the decoder's first self-attention over zero targets),
forward and backward, up to float rounding; with attention dropout the decoder keeps the
full path."""

from __future__ import annotations

import pytest
import torch

from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel, act_loss
from gelloforce.learning.act.transformer import Decoder, Encoder, attend

DIM, HEADS, FF = 32, 4, 64


def _grads(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {
        name: (p.grad.clone() if p.grad is not None else torch.zeros_like(p))
        for name, p in module.named_parameters()
    }


def test_first_token_equals_the_full_encoder_at_its_first_token() -> None:
    torch.manual_seed(0)
    encoder = Encoder(2, DIM, HEADS, FF, dropout=0.0).train()
    x = torch.randn(3, 9, DIM)
    pos = torch.randn(3, 9, DIM)
    mask = torch.zeros(3, 9, dtype=torch.bool)
    mask[1, 6:] = True  # a padded chunk end, as the CVAE sees it
    weights = torch.randn(DIM)

    full = encoder(x, pos, mask)[:, 0]
    (full @ weights).sum().backward()
    reference = _grads(encoder)
    encoder.zero_grad(set_to_none=True)
    short = encoder.first_token(x, pos, mask)
    (short @ weights).sum().backward()

    torch.testing.assert_close(short, full, rtol=1e-5, atol=1e-6)
    for name, grad in _grads(encoder).items():
        torch.testing.assert_close(grad, reference[name], rtol=1e-4, atol=1e-6, msg=name)


def test_decoder_zero_start_equals_the_decoder_on_explicit_zeros() -> None:
    torch.manual_seed(1)
    decoder = Decoder(2, DIM, HEADS, FF, dropout=0.0).train()
    memory = torch.randn(3, 7, DIM)
    pos = torch.randn(3, 7, DIM)
    query_pos = torch.randn(5, DIM).unsqueeze(0).expand(3, -1, -1)
    weights = torch.randn(DIM)

    full = decoder(torch.zeros_like(query_pos), memory, pos, query_pos)
    (full @ weights).sum().backward()
    reference = _grads(decoder)
    decoder.zero_grad(set_to_none=True)
    short = decoder(None, memory, pos, query_pos)
    (short @ weights).sum().backward()

    torch.testing.assert_close(short, full, rtol=1e-5, atol=1e-6)
    skipped = "layers.0.self_attn.in_proj_"
    for name, grad in _grads(decoder).items():
        if name.startswith(skipped):
            continue
        torch.testing.assert_close(grad, reference[name], rtol=1e-4, atol=1e-6, msg=name)
    # The query and key projections of that self-attention cannot change its output
    # (every value is the same vector) and the value weights multiply zeros: their full-
    # path gradients are rounding noise or exact zeros; the bias of the values is real.
    for suffix in ("weight", "bias"):
        ref = reference[skipped + suffix]
        assert ref[: 2 * DIM].abs().max() < 1e-5
    assert reference[skipped + "weight"][2 * DIM :].abs().max() == 0.0
    torch.testing.assert_close(
        _grads(decoder)[skipped + "bias"][2 * DIM :],
        reference[skipped + "bias"][2 * DIM :],
        rtol=1e-4,
        atol=1e-6,
    )


def test_decoder_with_attention_dropout_trains_on_the_full_path() -> None:
    torch.manual_seed(2)
    decoder = Decoder(1, DIM, HEADS, FF, dropout=0.3).train()
    memory, pos = torch.randn(2, 7, DIM), torch.randn(2, 7, DIM)
    query_pos = torch.randn(2, 5, DIM)
    torch.manual_seed(3)
    short = decoder(None, memory, pos, query_pos)
    torch.manual_seed(3)
    full = decoder(torch.zeros_like(query_pos), memory, pos, query_pos)
    assert torch.equal(short, full)  # same dropout draws: the same computation
    decoder.eval()  # without dropout the shortcut applies again
    torch.testing.assert_close(
        decoder(None, memory, pos, query_pos),
        decoder(torch.zeros_like(query_pos), memory, pos, query_pos),
        rtol=1e-5,
        atol=1e-6,
    )


@pytest.mark.parametrize("name", ["cpu", "paper"])
def test_model_with_shortcuts_equals_the_model_without(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = preset(name).model.replace(
        camera_names=("scene", "wrist"),
        backbone_norm="group",
        hidden_dim=64,
        dim_feedforward=128,
        chunk_size=12,
        backbone_stages=2,
        image_resize_hw=(24, 32),
        dropout=0.0,
    )
    torch.manual_seed(0)
    model = ACTModel(config).train()
    g = torch.Generator().manual_seed(4)
    qpos = torch.randn(3, config.state_dim, generator=g)
    images = torch.rand(3, 2, 3, 24, 32, generator=g)
    effort = torch.randn(3, config.effort_dim, generator=g)
    actions = torch.randn(3, config.chunk_size, config.action_dim, generator=g)
    is_pad = torch.zeros(3, config.chunk_size, dtype=torch.bool)
    is_pad[2, 8:] = True

    def run() -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        model.zero_grad(set_to_none=True)
        torch.manual_seed(5)  # the same CVAE noise
        out = model(qpos, images, effort, actions, is_pad)
        act_loss(out, actions, is_pad, config.kl_weight)["loss"].backward()
        return out.actions.detach(), _grads(model)

    fast, fast_grads = run()
    with monkeypatch.context() as patch:
        patch.setattr(
            Encoder,
            "first_token",
            lambda self, x, p, key_padding_mask=None: self(x, p, key_padding_mask)[:, 0],
        )
        original = Decoder.forward
        patch.setattr(
            Decoder,
            "forward",
            lambda self, tgt, mem, p, qp: original(self, torch.zeros_like(qp), mem, p, qp),
        )
        plain, plain_grads = run()
    torch.testing.assert_close(fast, plain, rtol=1e-4, atol=1e-5)
    for key, grad in fast_grads.items():
        if key.startswith("decoder.layers.0.self_attn.in_proj_"):
            continue  # see the test above
        torch.testing.assert_close(grad, plain_grads[key], rtol=1e-3, atol=1e-5, msg=key)


@pytest.mark.parametrize("kind", ["self", "cross", "self_masked", "first_row_masked"])
def test_attend_equals_the_module(kind: str) -> None:
    torch.manual_seed(6)
    attn = torch.nn.MultiheadAttention(DIM, HEADS, dropout=0.0, batch_first=True).train()
    x = torch.randn(3, 9, DIM, requires_grad=True)
    pos = torch.randn(3, 9, DIM)
    memory = torch.randn(3, 5, DIM, requires_grad=True)
    mask = torch.zeros(3, 9, dtype=torch.bool)
    mask[0, 4:] = True
    q = k = x + pos
    cases = {
        "self": (q, k, x, None),
        "cross": (q, memory + 1.0, memory, None),
        "self_masked": (q, k, x, mask),
        "first_row_masked": (q[:, :1], k, x, mask),
    }
    query, key, value, padding = cases[kind]
    weights = torch.randn(DIM)

    def run(fn):
        attn.zero_grad(set_to_none=True)
        x.grad = memory.grad = None
        out = fn()
        (out @ weights).sum().backward()
        grads = [p.grad.clone() for p in attn.parameters()]
        inputs = [t.grad.clone() for t in (x, memory) if t.grad is not None]
        return out.detach(), grads, inputs

    mine = run(lambda: attend(attn, query, key, value, padding))
    module = run(lambda: attn(query, key, value, key_padding_mask=padding, need_weights=False)[0])
    torch.testing.assert_close(mine[0], module[0], rtol=1e-5, atol=1e-6)
    for a, b in zip(mine[1] + mine[2], module[1] + module[2], strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
