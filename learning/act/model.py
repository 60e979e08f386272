"""The ACT network: a CVAE over action chunks with a transformer encoder-decoder.

Training (actions given): a CVAE encoder reads [CLS, joint state, action chunk] and
produces the style variable z ~ N(mu, sigma). The policy's transformer encoder reads
[z, joint state, (force), image features of every camera]; the decoder turns k learned
queries into k future leader joint targets. At deployment z = 0 (the prior's mean).
All low-dimensional inputs and outputs are normalised (see normalization.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from gelloforce.learning.act.backbone import ResNet18Backbone
from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.act.positional import sine_2d, sinusoid_table
from gelloforce.learning.act.transformer import Decoder, Encoder


@dataclass
class ACTOutput:
    actions: torch.Tensor  # (B, k, action_dim), normalised
    mu: torch.Tensor | None  # (B, latent) when the CVAE encoder ran
    logvar: torch.Tensor | None


class ACTModel(nn.Module):
    vae_pos: torch.Tensor  # fixed sine positions of the CVAE encoder (a buffer)

    def __init__(self, config: ACTConfig) -> None:
        super().__init__()
        self.config = config
        dim = config.hidden_dim
        self.backbone: ResNet18Backbone | None = None
        self.input_proj: nn.Conv2d | None = None
        if config.camera_names:
            self.backbone = ResNet18Backbone(
                config.backbone_stages, config.pretrained_backbone_path, config.backbone_norm
            )
            self.input_proj = nn.Conv2d(self.backbone.num_channels, dim, kernel_size=1)

        # CVAE encoder: [CLS, qpos, a_1..a_k] with a fixed sine table as positions.
        self.cls_embed = nn.Embedding(1, dim)
        self.vae_state_proj = nn.Linear(config.state_dim, dim)
        self.vae_action_proj = nn.Linear(config.action_dim, dim)
        self.vae_encoder = Encoder(
            config.vae_encoder_layers, dim, config.num_heads, config.dim_feedforward, config.dropout
        )
        self.latent_head = nn.Linear(dim, 2 * config.latent_dim)
        self.register_buffer(
            "vae_pos", sinusoid_table(config.chunk_size + 2, dim).unsqueeze(0), persistent=False
        )

        # Policy: tokens [z, state, (force)] + image tokens -> encoder -> k queries.
        concat_force = config.uses_force and config.force_mode == "concat"
        state_in = config.state_dim + (config.effort_dim if concat_force else 0)
        self.state_proj = nn.Linear(state_in, dim)
        self.latent_proj = nn.Linear(config.latent_dim, dim)
        self.force_proj = (
            nn.Linear(config.effort_dim, dim)
            if config.uses_force and config.force_mode == "token"
            else None
        )
        self.env_proj = nn.Linear(config.env_state_dim, dim) if config.env_state_dim else None
        self.num_extra_tokens = 2 + (self.force_proj is not None) + (self.env_proj is not None)
        self.extra_pos = nn.Embedding(self.num_extra_tokens, dim)
        self.encoder = Encoder(
            config.encoder_layers, dim, config.num_heads, config.dim_feedforward, config.dropout
        )
        self.decoder = Decoder(
            config.decoder_layers, dim, config.num_heads, config.dim_feedforward, config.dropout
        )
        self.query_embed = nn.Embedding(config.chunk_size, dim)
        self.action_head = nn.Linear(dim, config.action_dim)
        # Image-token positions by (h, w, cameras, device, dtype): constants, not state.
        self._positions: dict[tuple[int, int, int, torch.device, torch.dtype], torch.Tensor] = {}

    @property
    def backbone_weights_path(self) -> str | None:
        return None if self.backbone is None else self.backbone.weights_path

    def backbone_parameters(self) -> list[nn.Parameter]:
        if self.backbone is None:
            return []
        return [p for p in self.backbone.parameters() if p.requires_grad]

    def other_parameters(self) -> list[nn.Parameter]:
        backbone = {id(p) for p in self.backbone_parameters()}
        return [p for p in self.parameters() if id(p) not in backbone and p.requires_grad]

    def _encode_style(
        self, qpos: torch.Tensor, actions: torch.Tensor, is_pad: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        batch = qpos.shape[0]
        cls = self.cls_embed.weight.expand(batch, 1, -1)  # (B, 1, D)
        state = self.vae_state_proj(qpos).unsqueeze(1)  # (B, 1, D)
        acts = self.vae_action_proj(actions)  # (B, k, D)
        seq = torch.cat([cls, state, acts], dim=1)  # (B, k+2, D)
        mask = torch.cat([torch.zeros(batch, 2, dtype=torch.bool, device=qpos.device), is_pad], 1)
        # Only the CLS token's output is read: the last layer computes that row alone.
        cls_out = self.vae_encoder.first_token(
            seq, self.vae_pos.expand(batch, -1, -1), key_padding_mask=mask
        )
        mu, logvar = self.latent_head(cls_out).chunk(2, dim=-1)  # (B, latent) each
        return mu, logvar

    def _image_tokens(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """images (B, N, 3, H, W) in [0, 1] -> tokens (B, N*h*w, D) and their positions."""
        batch, cams = images.shape[:2]
        flat = images.flatten(0, 1)  # (B*N, 3, H, W): one backbone pass for all views
        if self.config.image_resize_hw is not None:
            flat = F.interpolate(
                flat, size=self.config.image_resize_hw, mode="bilinear", align_corners=False
            )
        assert self.backbone is not None and self.input_proj is not None
        features = self.input_proj(self.backbone(flat))  # (B*N, D, h, w)
        dim, height, width = features.shape[1:]
        # As ACT: views side by side along the width, each with the same 2-D positions.
        features = features.view(batch, cams, dim, height, width).permute(0, 2, 3, 1, 4)
        tokens = features.reshape(batch, dim, height * cams * width).transpose(1, 2)
        return tokens, self._image_positions(height, width, cams, tokens).expand(batch, -1, -1)

    def _image_positions(
        self, height: int, width: int, cams: int, like: torch.Tensor
    ) -> torch.Tensor:
        """(1, cams*h*w, D) fixed positions of the image tokens, computed once per shape."""
        key = (height, width, cams, like.device, like.dtype)
        pos = self._positions.get(key)
        if pos is None:
            dim = self.config.hidden_dim
            grid = sine_2d(height, width, dim).to(like.device, like.dtype).repeat(1, 1, cams)
            pos = self._positions[key] = grid.flatten(1).transpose(0, 1).unsqueeze(0)
        return pos

    def forward(
        self,
        qpos: torch.Tensor,
        images: torch.Tensor,
        effort: torch.Tensor | None = None,
        actions: torch.Tensor | None = None,
        is_pad: torch.Tensor | None = None,
        *,
        sample_latent: bool = True,
        env_state: torch.Tensor | None = None,
    ) -> ACTOutput:
        """Predict a chunk of k normalised actions.

        Args:
            qpos: (B, state_dim) normalised leader joints.
            images: (B, N_cams, 3, H, W) float in [0, 1], cameras in config order.
            effort: (B, effort_dim) normalised tau_ext; required for ``position+force``,
                ignored for ``position`` (so that variant cannot see force at all).
            actions: (B, k, action_dim) normalised targets: runs the CVAE encoder.
            is_pad: (B, k) True where the chunk runs past the episode end.
            sample_latent: draw z from the posterior (training) or use its mean.
            env_state: (B, env_state_dim) normalised object state; required when the
                model was configured with ``env_state_dim`` > 0.
        """
        cfg = self.config
        batch = qpos.shape[0]
        if cfg.uses_force and effort is None:
            raise ValueError("this model was configured with inputs=position+force: pass effort")
        mu = logvar = None
        if actions is not None:
            if is_pad is None:
                is_pad = torch.zeros(actions.shape[:2], dtype=torch.bool, device=qpos.device)
            mu, logvar = self._encode_style(qpos, actions, is_pad)
            z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu) if sample_latent else mu
        else:
            z = torch.zeros(batch, cfg.latent_dim, device=qpos.device, dtype=qpos.dtype)

        state_in = qpos
        if cfg.uses_force and cfg.force_mode == "concat":
            if effort is None:
                raise ValueError("this policy reads force: give effort")
            state_in = torch.cat([qpos, effort], dim=-1)
        extra = [self.latent_proj(z), self.state_proj(state_in)]
        if self.force_proj is not None:
            extra.append(self.force_proj(effort))
        if self.env_proj is not None:
            if env_state is None:
                raise ValueError("this model reads the task's env_state: pass env_state")
            extra.append(self.env_proj(env_state))
        extra_tokens = torch.stack(extra, dim=1)  # (B, 2..4, D)
        extra_pos = self.extra_pos.weight.unsqueeze(0).expand(batch, -1, -1)
        if self.backbone is not None:
            image_tokens, image_pos = self._image_tokens(images)
            tokens = torch.cat([extra_tokens, image_tokens], dim=1)  # (B, S, D)
            pos = torch.cat([extra_pos, image_pos], 1)
        else:
            tokens, pos = extra_tokens, extra_pos
        memory = self.encoder(tokens, pos)
        query_pos = self.query_embed.weight.unsqueeze(0).expand(batch, -1, -1)  # (B, k, D)
        hidden = self.decoder(None, memory, pos, query_pos)  # from zeros, as DETR/ACT
        return ACTOutput(self.action_head(hidden), mu, logvar)


def act_loss(
    output: ACTOutput, actions: torch.Tensor, is_pad: torch.Tensor, kl_weight: float
) -> dict[str, torch.Tensor]:
    """L1 over the valid (non-padded) chunk entries + beta * KL(q(z|a,s) || N(0, I)).

    KL is summed over latent dimensions and averaged over the batch, as in ACT.
    """
    # In float32 whatever precision the forward pass ran at (bf16 autocast).
    predicted = output.actions.float()
    valid = (~is_pad).unsqueeze(-1).to(actions.dtype)  # (B, k, 1)
    l1 = (torch.abs(predicted - actions) * valid).sum() / (
        valid.sum() * actions.shape[-1]
    ).clamp_min(1.0)
    if output.mu is None or output.logvar is None:
        kl = torch.zeros((), device=actions.device)
    else:
        mu, logvar = output.mu.float(), output.logvar.float()
        kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp())).sum(-1).mean()
    return {"loss": l1 + kl_weight * kl, "l1": l1, "kl": kl}
