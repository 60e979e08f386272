"""Frozen batch norm applied by the convolution before it, not as a pass of its own.

A frozen batch norm is a fixed per-channel affine map, so ``bn(conv(x))`` equals a
convolution whose weights are scaled by the norm's ``scale`` and whose bias is its
``shift``: the same function, computed on the 64-512 weight rows instead of on every
pixel of every feature map. In ResNet18 at 240x320 the norms' elementwise passes (and
their backward) are a large part of the backbone's time on a CPU, where they are bound
by memory, not arithmetic (docs/benchmarks.md, *ACT against LeRobot*).

The fold is done on the fly in each forward pass (a few thousand multiplications), so
the convolution's own weights are what is trained and saved: the state dict is exactly
torchvision's (``conv.weight``, ``bn.weight``/``bias``/``running_mean``/``running_var``),
ImageNet weights load unchanged, and gradients flow to the convolution as before.
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models.resnet import BasicBlock
from torchvision.ops.misc import FrozenBatchNorm2d


class FoldedFrozenBatchNorm2d(FrozenBatchNorm2d):
    """A frozen batch norm whose convolution applies it: its forward is the identity;
    it keeps its buffers (and their state-dict names) and says what to fold."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x

    def scale_shift(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-channel ``scale``, ``shift`` with ``bn(y) == y * scale + shift``."""
        scale = self.weight * (self.running_var + self.eps).rsqrt()
        return scale, self.bias - self.running_mean * scale


class ConvFrozenBN(nn.Conv2d):
    """A convolution followed by its (folded) frozen batch norm, in one convolution."""

    norm: FoldedFrozenBatchNorm2d

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        scale, shift = self.norm.scale_shift()
        weight = self.weight * scale.view(-1, 1, 1, 1)
        bias = shift if self.bias is None else self.bias * scale + shift
        return self._conv_forward(x, weight, bias)


def _fold_pair(conv: nn.Module, norm: nn.Module) -> None:
    if not (type(conv) is nn.Conv2d and type(norm) is FrozenBatchNorm2d):
        raise TypeError(f"expected Conv2d then FrozenBatchNorm2d, got {type(conv)}, {type(norm)}")
    norm.__class__ = FoldedFrozenBatchNorm2d
    conv.__class__ = ConvFrozenBN
    # Not a submodule of the convolution: the norm stays registered where torchvision put
    # it, so the state dict's names do not change.
    object.__setattr__(conv, "norm", norm)


def fold_frozen_batch_norms(net: nn.Module) -> int:
    """Fold every frozen batch norm of a torchvision ResNet (stem, blocks, downsamples)
    into its convolution, in place; returns how many were folded."""
    folded = 0
    stem_conv, stem_norm = getattr(net, "conv1", None), getattr(net, "bn1", None)
    if isinstance(stem_norm, FrozenBatchNorm2d) and stem_conv is not None:
        _fold_pair(stem_conv, stem_norm)
        folded += 1
    for block in net.modules():
        if not isinstance(block, BasicBlock):
            continue
        for conv, norm in ((block.conv1, block.bn1), (block.conv2, block.bn2)):
            _fold_pair(conv, norm)
            folded += 1
        if block.downsample is not None:
            _fold_pair(block.downsample[0], block.downsample[1])
            folded += 1
    return folded
