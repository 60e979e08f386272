"""Tests for learning/act/backbone.py: ImageNet weights from disk only, never downloaded."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import torch
from torchvision.models import resnet18

from gelloforce.learning.act.backbone import ResNet18Backbone, find_imagenet_weights


def test_weights_in_torch_cache_are_used(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    checkpoints = tmp_path / "hub" / "checkpoints"
    checkpoints.mkdir(parents=True)
    torch.manual_seed(123)
    reference = resnet18(weights=None).state_dict()  # stands in for the ImageNet file
    torch.save(reference, checkpoints / "resnet18-f37072fd.pth")
    assert find_imagenet_weights() == checkpoints / "resnet18-f37072fd.pth"
    backbone = ResNet18Backbone(stages=4)
    torch.testing.assert_close(backbone.body[0].weight, reference["conv1.weight"])
    torch.testing.assert_close(backbone.body[4][0].conv1.weight, reference["layer1.0.conv1.weight"])
    assert backbone.weights_path is not None


def test_without_weights_random_init_with_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with caplog.at_level(logging.WARNING, logger="gelloforce.learning.act.backbone"):
        backbone = ResNet18Backbone(stages=2)
    assert backbone.weights_path is None
    assert "random weights" in caplog.text
    features = backbone(torch.rand(1, 3, 48, 64))
    assert features.shape == (1, 128, 6, 8)  # stride 8 after layer2
    with pytest.raises(FileNotFoundError):
        find_imagenet_weights(tmp_path / "missing.pth")
