"""ResNet18 image backbone (torchvision), with ImageNet weights only if already on disk.

Nothing is ever downloaded: we look for the file torchvision would have cached
(``$TORCH_HOME/hub/checkpoints/resnet18-*.pth``) or for an explicit path, and otherwise
start from random weights with a warning, so a training run on an offline machine works
and says what it did. Batch norm is frozen (DETR/ACT do the same): statistics do not
depend on the batch, so training and deployment compute the same features; each frozen
norm is folded into the convolution before it (``frozen_bn.py``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import torch
from torch import nn
from torchvision.models import resnet18
from torchvision.ops.misc import FrozenBatchNorm2d

from gelloforce.learning.act.frozen_bn import fold_frozen_batch_norms

log = logging.getLogger(__name__)

#: Output channels of ResNet18 after stage 1..4.
STAGE_CHANNELS = (64, 128, 256, 512)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def find_imagenet_weights(explicit_path: str | os.PathLike[str] | None = None) -> Path | None:
    """Path of ImageNet ResNet18 weights on this machine, or None. Never downloads."""
    if explicit_path is not None:
        path = Path(explicit_path)
        if not path.is_file():
            raise FileNotFoundError(f"backbone weights {path} not found")
        return path
    checkpoints = Path(torch.hub.get_dir()) / "checkpoints"
    found = sorted(checkpoints.glob("resnet18-*.pth"))
    return found[0] if found else None


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with groups of 16 channels (4 groups in ResNet18's first stage): per
    image, so a batch of 8 normalises exactly as a single deployment frame does."""
    return nn.GroupNorm(max(1, channels // 16), channels)


def resolve_norm(norm: str, weights_path: str | os.PathLike[str] | None = None) -> str:
    """``auto`` -> ``frozen_bn`` where ImageNet weights exist here, else ``group``."""
    if norm != "auto":
        return norm
    return "frozen_bn" if find_imagenet_weights(weights_path) is not None else "group"


class ResNet18Backbone(nn.Module):
    """ResNet18 trunk up to ``stages`` residual stages; returns (B, C, h, w) features.

    ``norm`` is ``frozen_bn`` (for ImageNet weights), ``group`` (from scratch) or
    ``auto`` (see :func:`resolve_norm`). GroupNorm cannot take ImageNet's batch-norm
    weights, so ``group`` always starts from random weights.
    """

    def __init__(
        self,
        stages: int = 4,
        weights_path: str | os.PathLike[str] | None = None,
        norm: str = "frozen_bn",
    ):
        super().__init__()
        norm = resolve_norm(norm, weights_path)
        self.norm = norm
        if norm == "group":
            net = resnet18(weights=None, norm_layer=group_norm)
        elif norm == "frozen_bn":
            net = resnet18(weights=None, norm_layer=FrozenBatchNorm2d)
        else:
            raise ValueError(f"unknown backbone norm {norm!r}")
        found = find_imagenet_weights(weights_path) if norm == "frozen_bn" else None
        if norm == "group":
            log.info("backbone: GroupNorm, random initial weights (from-scratch recipe)")
        elif found is None:
            log.warning(
                "no ImageNet ResNet18 weights in %s (or config); backbone starts from random "
                "weights (place resnet18-*.pth there to use them; nothing is downloaded)",
                Path(torch.hub.get_dir()) / "checkpoints",
            )
        else:
            state = torch.load(found, map_location="cpu", weights_only=True)
            net.load_state_dict(state)
            log.info("backbone: ImageNet weights from %s", found)
        self.weights_path: str | None = str(found) if found else None
        if norm == "frozen_bn":
            # Each frozen norm applied by its convolution: the same function and state
            # dict, without a pass over every feature map (learning/act/frozen_bn.py).
            fold_frozen_batch_norms(net)
        layers = [net.layer1, net.layer2, net.layer3, net.layer4][:stages]
        self.body = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, *layers)
        self.num_channels = STAGE_CHANNELS[stages - 1]
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    mean: torch.Tensor  # ImageNet normalisation, registered as buffers in __init__
    std: torch.Tensor

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """images: (B, 3, H, W) float in [0, 1] -> (B, C, h, w)."""
        return self.body((images - self.mean) / self.std)
