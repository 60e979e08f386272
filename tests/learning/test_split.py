"""Tests for learning/split.py: the paper's 22/3 split, seeded."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.learning.split import split_episodes

EPISODES = [Path(f"episode_{i}.hdf5") for i in range(25)]


def test_paper_split_is_seeded_and_disjoint() -> None:
    train, val = split_episodes(EPISODES, seed=0)
    assert (len(train), len(val)) == (22, 3)
    assert set(train).isdisjoint(val) and set(train) | set(val) == set(EPISODES)
    assert split_episodes(EPISODES, seed=0) == (train, val)
    assert split_episodes(EPISODES, seed=1)[1] != val


@pytest.mark.parametrize(("count", "num_val"), [(2, 1), (5, 1), (10, 1), (50, 6), (100, 12)])
def test_other_counts_keep_the_ratio(count: int, num_val: int) -> None:
    _train, val = split_episodes([Path(f"episode_{i}.hdf5") for i in range(count)], seed=3)
    assert len(val) == num_val


def test_too_few_episodes() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        split_episodes(EPISODES[:1], seed=0)
