"""Tests for episode/info.py: the dataset summary."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.episode import dataset_info
from gelloforce.episode.synthetic import write_synthetic_dataset


def test_summary_counts_lengths_and_success(tmp_path: Path) -> None:
    write_synthetic_dataset(tmp_path, 5, num_steps=6, cameras=("top", "wrist"), image_hw=(8, 10))
    (tmp_path / "episode_5.hdf5.partial").write_bytes(b"junk")
    info = dataset_info(tmp_path)
    assert info.num_episodes == 5
    assert info.lengths == [6] * 5
    assert info.total_steps == 30
    assert info.success_rate == pytest.approx(0.8)  # episode 4 is labelled a failure
    assert info.cameras == {"top": [8, 10], "wrist": [8, 10]}
    assert info.controllers == {"fp": 5}
    assert info.k_f_values == [0.5]
    assert info.rate_hz == [50.0]
    assert info.durations_s == pytest.approx([0.1] * 5)
    assert info.partial_files == ["episode_5.hdf5.partial"]
    text = info.format()
    assert "5 episodes" in text and "80%" in text and "partial" in text
    assert info.to_dict()["episodes"][0]["name"] == "episode_0.hdf5"


def test_empty_directory(tmp_path: Path) -> None:
    info = dataset_info(tmp_path)
    assert info.num_episodes == 0
    assert info.success_rate is None
    assert "0 episodes" in info.format()
