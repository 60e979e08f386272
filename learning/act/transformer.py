"""DETR-style transformer layers: position embeddings are added to queries and keys at
every layer (not once at the input, as ``nn.TransformerEncoderLayer`` would), which is
what ACT inherits from DETR. Post-norm, ReLU feed-forward, like ACT's defaults.

Two shortcuts skip work whose result is known without doing it (the same function, up
to float rounding; tests/learning/act/test_transformer_shortcuts.py):

- :meth:`Encoder.first_token`: the CVAE encoder's output is read at its first (CLS)
  token only, so its last layer attends from that token alone and runs its output
  projection and feed-forward on one row instead of k + 2.
- The decoder starts from zeros (DETR, ACT). Self-attention over zero targets returns
  the value projection's bias for every query (softmax weights sum to 1), so the first
  layer's self-attention is ``out_proj(b_v)``, one vector, whatever the queries are;
  valid where attention dropout is off (the CPU recipes train with dropout 0, and
  inference never drops).

Attention runs through :func:`attend` on ``nn.MultiheadAttention``'s own parameters (the
state dict is unchanged): batch-first all the way, so none of the module's transposed
copies of queries, keys and values, and one projection for queries and keys where they
are the same tensor (the position-embedded input of a self-attention).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def attend(
    attn: nn.MultiheadAttention,
    query: torch.Tensor,
    key: torch.Tensor,
    value: torch.Tensor,
    key_padding_mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """``attn(query, key, value, key_padding_mask, need_weights=False)[0]`` for a
    batch-first module with packed projections and no extra biases: (B, L, D)."""
    assert attn.batch_first and attn._qkv_same_embed_dim and attn.bias_k is None
    batch, length, dim = query.shape
    source = key.shape[1]
    heads = attn.num_heads
    weight, bias = attn.in_proj_weight, attn.in_proj_bias
    assert bias is not None
    if query is key:  # one product for both: [W_q; W_k]
        q, k = F.linear(query, weight[: 2 * dim], bias[: 2 * dim]).split(dim, dim=-1)  # type: ignore[no-untyped-call]
    else:
        q = F.linear(query, weight[:dim], bias[:dim])
        k = F.linear(key, weight[dim : 2 * dim], bias[dim : 2 * dim])
    v = F.linear(value, weight[2 * dim :], bias[2 * dim :])
    q = q.view(batch, length, heads, -1).transpose(1, 2)  # (B, H, L, D/H)
    k = k.view(batch, source, heads, -1).transpose(1, 2)
    v = v.view(batch, source, heads, -1).transpose(1, 2)
    mask = None
    if key_padding_mask is not None:  # as the module: -inf where True, one row per batch
        mask = torch.zeros(batch, 1, 1, source, dtype=q.dtype, device=q.device)
        mask.masked_fill_(key_padding_mask.view(batch, 1, 1, source), float("-inf"))
    dropout = attn.dropout if attn.training else 0.0
    out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=dropout)
    out = out.transpose(1, 2).reshape(batch, length, dim)
    return F.linear(out, attn.out_proj.weight, attn.out_proj.bias)


class EncoderLayer(nn.Module):
    def __init__(self, dim: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.ff = nn.Sequential(
            nn.Linear(dim, ff_dim), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff_dim, dim)
        )
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.drop1 = nn.Dropout(dropout)
        self.drop2 = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        pos: torch.Tensor,
        key_padding_mask: torch.Tensor | None = None,
        *,
        first_only: bool = False,
    ) -> torch.Tensor:
        """x, pos: (B, S, D); key_padding_mask: (B, S) True = ignore. ``first_only``:
        return the first token's output alone, (B, 1, D) (it still attends to all)."""
        q = k = x + pos
        values = x
        if first_only:
            q, x = q[:, :1], x[:, :1]
        attended = attend(self.attn, q, k, values, key_padding_mask)
        x = self.norm1(x + self.drop1(attended))
        return self.norm2(x + self.drop2(self.ff(x)))


class DecoderLayer(nn.Module):
    def __init__(self, dim: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.ff = nn.Sequential(
            nn.Linear(dim, ff_dim), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff_dim, dim)
        )
        self.norms = nn.ModuleList(nn.LayerNorm(dim) for _ in range(3))
        self.drops = nn.ModuleList(nn.Dropout(dropout) for _ in range(3))

    def forward(
        self,
        tgt: torch.Tensor | None,
        memory: torch.Tensor,
        pos: torch.Tensor,
        query_pos: torch.Tensor,
    ) -> torch.Tensor:
        """tgt, query_pos: (B, k, D); memory, pos: (B, S, D). ``tgt`` None: zeros."""
        if tgt is None and self._zero_start_is_exact():
            tgt = self._zero_start_self_attention().expand_as(query_pos)
        else:
            if tgt is None:
                tgt = torch.zeros_like(query_pos)
            q = k = tgt + query_pos
            x = attend(self.self_attn, q, k, tgt)
            tgt = self.norms[0](tgt + self.drops[0](x))
        x = attend(self.cross_attn, tgt + query_pos, memory + pos, memory)
        tgt = self.norms[1](tgt + self.drops[1](x))
        return self.norms[2](tgt + self.drops[2](self.ff(tgt)))

    def _zero_start_is_exact(self) -> bool:
        """Whether self-attention over zero targets is ``out_proj(b_v)`` (the module
        docstring): no attention dropout at work, the default projections."""
        attn = self.self_attn
        return bool(
            (not self.training or (attn.dropout == 0.0 and self.drops[0].p == 0.0))
            and attn.in_proj_bias is not None
            and attn.bias_k is None
            and not attn.add_zero_attn
            and attn._qkv_same_embed_dim
        )

    def _zero_start_self_attention(self) -> torch.Tensor:
        """``norm(0 + self_attn(0 + query_pos, 0 + query_pos, 0))`` as one (D,) vector:
        every value is the value bias, so every query's attention returns it."""
        attn = self.self_attn
        assert attn.in_proj_bias is not None
        dim = attn.embed_dim
        value = F.linear(attn.in_proj_bias[2 * dim :], attn.out_proj.weight, attn.out_proj.bias)
        return self.norms[0](self.drops[0](value))


class Encoder(nn.Module):
    def __init__(self, layers: int, dim: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            EncoderLayer(dim, heads, ff_dim, dropout) for _ in range(layers)
        )

    def forward(
        self, x: torch.Tensor, pos: torch.Tensor, key_padding_mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, pos, key_padding_mask)
        return x

    def first_token(
        self, x: torch.Tensor, pos: torch.Tensor, key_padding_mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``self(x, pos, key_padding_mask)[:, 0]`` without computing the other tokens'
        outputs of the last layer: (B, D)."""
        *inner, last = self.layers
        for layer in inner:
            x = layer(x, pos, key_padding_mask)
        return last(x, pos, key_padding_mask, first_only=True)[:, 0]


class Decoder(nn.Module):
    """Stack of decoder layers with a final LayerNorm (DETR's ``decoder_norm``)."""

    def __init__(self, layers: int, dim: int, heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            DecoderLayer(dim, heads, ff_dim, dropout) for _ in range(layers)
        )
        self.norm = nn.LayerNorm(dim)

    def forward(
        self,
        tgt: torch.Tensor | None,
        memory: torch.Tensor,
        pos: torch.Tensor,
        query_pos: torch.Tensor,
    ) -> torch.Tensor:
        """``tgt`` None: the decoder starts from zeros (DETR, ACT), without computing the
        first layer's self-attention over them (the module docstring)."""
        for layer in self.layers:
            tgt = layer(tgt, memory, pos, query_pos)
        return self.norm(tgt)
