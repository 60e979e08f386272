"""Image augmentation for training from scratch: random shifts (DrQ, Kostrikov et al.).

With a few hundred scenes a randomly initialised ResNet memorises where pixels are
instead of learning what they show; shifting each image by a few pixels (replicate
padding, then a random crop of the original size) makes position within the frame an
unreliable cue. The probe in docs/learning.md halved the object-pose error of a linear
head on the backbone with +-3 px shifts. It runs on the batch, in training only, from
the torch RNG, so a resumed run draws the same shifts.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def random_shift(images: torch.Tensor, pad: int) -> torch.Tensor:
    """Shift each image of ``images`` (B, N, C, H, W) by its own integer offset in
    [-pad, pad] along both axes; edges are replicated. ``pad`` 0 returns the input.

    One gather per axis from the images themselves: replicate padding followed by a
    crop at (dy, dx) reads pixel ``clamp(y + dy - pad)``, ``clamp(x + dx - pad)``, so no
    padded copy is built (the same pixels and the same RNG draws as pad-then-crop,
    :func:`random_shift_padded`)."""
    if pad <= 0:
        return images
    return _shift(images, pad, 3, 4)


def random_shift_frames(frames: torch.Tensor, pad: int) -> torch.Tensor:
    """:func:`random_shift` on frames as stored, (B, N, H, W, C) uint8 (a quarter of the
    bytes of float images): the same draws, so converting afterwards gives exactly
    ``random_shift`` of the converted frames."""
    if pad <= 0:
        return frames
    return _shift(frames, pad, 2, 3)


def _shift(images: torch.Tensor, pad: int, h_dim: int, w_dim: int) -> torch.Tensor:
    """Shift along dims ``h_dim``/``w_dim`` of a (B, N, ...) tensor, one offset per image."""
    batch, cams = images.shape[:2]
    height, width = images.shape[h_dim], images.shape[w_dim]
    flat = images.flatten(0, 1)  # (B*N, ...): the image axis first
    count, device = flat.shape[0], images.device
    dy = torch.randint(0, 2 * pad + 1, (count,), device=device)
    dx = torch.randint(0, 2 * pad + 1, (count,), device=device)
    rows = (dy[:, None] - pad + torch.arange(height, device=device)).clamp_(0, height - 1)
    cols = (dx[:, None] - pad + torch.arange(width, device=device)).clamp_(0, width - 1)

    def index(values: torch.Tensor, dim: int) -> torch.Tensor:
        shape = [count] + [1] * (flat.dim() - 1)
        shape[dim] = values.shape[1]
        return values.view(shape).expand(flat.shape)

    # Whole rows first, then columns within them.
    picked = flat.gather(h_dim - 1, index(rows, h_dim - 1))
    shifted = picked.gather(w_dim - 1, index(cols, w_dim - 1))
    return shifted.view(batch, cams, *shifted.shape[1:])


def random_shift_padded(images: torch.Tensor, pad: int) -> torch.Tensor:
    """The first implementation (replicate-pad, then one advanced-indexing crop), kept
    as the reference :func:`random_shift` must equal."""
    if pad <= 0:
        return images
    batch, cams, channels, height, width = images.shape
    flat = images.reshape(batch * cams, channels, height, width)
    padded = F.pad(flat, (pad, pad, pad, pad), mode="replicate")
    count = flat.shape[0]
    dy = torch.randint(0, 2 * pad + 1, (count,), device=images.device)
    dx = torch.randint(0, 2 * pad + 1, (count,), device=images.device)
    rows = (dy[:, None] + torch.arange(height, device=images.device))[:, None, :, None]
    cols = (dx[:, None] + torch.arange(width, device=images.device))[:, None, None, :]
    which = torch.arange(count, device=images.device)[:, None, None, None]
    chans = torch.arange(channels, device=images.device)[None, :, None, None]
    shifted = padded[which, chans, rows, cols]  # (B*N, C, H, W)
    return shifted.reshape(batch, cams, channels, height, width)
