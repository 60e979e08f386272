"""Tests for learning/act/config.py: validation and presets."""

from __future__ import annotations

import pytest

from gelloforce.learning.act.config import PRESETS, ACTConfig, preset


def test_defaults_are_the_papers_settings() -> None:
    cfg = ACTConfig()
    assert (cfg.hidden_dim, cfg.dim_feedforward, cfg.chunk_size, cfg.kl_weight) == (
        512,
        3200,
        50,
        50.0,
    )
    assert cfg.decoder_layers == 1  # ACT builds 7 but only the first one's output is used
    assert cfg.encoder_layers == 4
    assert preset("paper").model == cfg


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"inputs": "force"}, "inputs"),
        ({"force_mode": "film"}, "force_mode"),
        ({"camera_names": ()}, "camera"),
        ({"camera_names": ("a", "a")}, "duplicate"),
        ({"hidden_dim": 66, "num_heads": 2}, "multiple of 4"),
        ({"hidden_dim": 64, "num_heads": 3}, "divisible"),
        ({"chunk_size": 0}, "chunk_size"),
        ({"dropout": 1.0}, "dropout"),
        ({"backbone_stages": 5}, "backbone_stages"),
        ({"image_resize_hw": (4, 4)}, "image_resize_hw"),
        ({"state_source": "hand"}, "state_source"),
    ],
)
def test_invalid_settings_raise(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ACTConfig(**changes)


def test_dict_round_trip_and_presets() -> None:
    for item in PRESETS.values():
        assert ACTConfig.from_dict(item.model.to_dict()) == item.model
    with pytest.raises(ValueError, match="unknown preset"):
        preset("huge")


def test_state_is_the_followers_and_old_policies_keep_the_leaders() -> None:
    assert ACTConfig().state_source == "follower"  # ACT: puppet joints in, master out
    saved_before_the_option = ACTConfig().to_dict()
    del saved_before_the_option["state_source"]
    assert ACTConfig.from_dict(saved_before_the_option).state_source == "leader"
