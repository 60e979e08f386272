"""Tests for episode/reader.py: listing order, partial files, next index."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.episode import list_episodes, load_episode, next_episode_index
from gelloforce.episode.synthetic import write_synthetic_episode


def test_list_orders_numerically_and_skips_partials(tmp_path: Path) -> None:
    for index in (10, 2, 1):
        write_synthetic_episode(tmp_path, index, num_steps=3, image_hw=(8, 8))
    (tmp_path / "episode_11.hdf5.partial").write_bytes(b"")
    assert [p.name for p in list_episodes(tmp_path)] == [
        "episode_1.hdf5",
        "episode_2.hdf5",
        "episode_10.hdf5",
    ]
    assert next_episode_index(tmp_path) == 12  # a partial still holds its index


def test_load_without_images(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=5, cameras=("a", "b"), image_hw=(8, 8))
    episode = load_episode(path, load_images=False)
    assert episode.images == {}
    assert episode.num_steps == 5
    assert set(load_episode(path).images) == {"a", "b"}


def test_missing_directory_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        list_episodes(tmp_path / "nope")
    assert next_episode_index(tmp_path / "nope") == 0


def test_datasets_recorded_as_h5_are_still_read_beside_new_ones(tmp_path: Path) -> None:
    """Before the writer took ACT's ``.hdf5`` name it wrote ``.h5``: both are episodes."""
    from gelloforce.episode import EpisodeWriter

    old = write_synthetic_episode(tmp_path, 0, num_steps=3, image_hw=(8, 8))
    old.rename(old.with_suffix(".h5"))
    (tmp_path / "episode_3.h5.partial").write_bytes(b"")
    write_synthetic_episode(tmp_path, 1, num_steps=4, image_hw=(8, 8))
    assert [p.name for p in list_episodes(tmp_path)] == ["episode_0.h5", "episode_1.hdf5"]
    assert load_episode(tmp_path / "episode_0.h5").num_steps == 3
    assert next_episode_index(tmp_path) == 4  # the legacy partial holds its index too
    with pytest.raises(FileExistsError, match=r"episode_0\.h5 already exists"):
        EpisodeWriter(tmp_path, 0, cameras={}, dof=8, metadata={})
