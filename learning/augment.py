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
    [-pad, pad] along both axes; edges are replicated. ``pad`` 0 returns the input."""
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
