"""Seeded train/validation split of episodes: the paper's 22/3 of 25, same ratio otherwise."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

#: 3 validation episodes out of 25, as in the paper.
VAL_FRACTION = 3 / 25
#: Fewest episodes a run can split (1 train + 1 validation).
MIN_EPISODES = 2


def trainable_episodes(data_dir: str | Path, successful_only: bool = True) -> list[Path]:
    """The finished episodes of ``data_dir`` a run trains on: the successful ones only,
    unless ``successful_only`` is off (a failed demonstration teaches the failure)."""
    from gelloforce.episode import list_episodes
    from gelloforce.episode.reader import load_metadata

    episodes = list_episodes(data_dir)
    if not successful_only:
        return list(episodes)
    return [p for p in episodes if bool(load_metadata(p).get("success", False))]


def split_episodes(
    episodes: Sequence[Path], seed: int, val_fraction: float = VAL_FRACTION
) -> tuple[list[Path], list[Path]]:
    """Return (train, val): ``round(n * val_fraction)`` validation episodes, at least 1.

    Raises:
        ValueError: fewer than 2 episodes (nothing left to train or to validate on).
    """
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
    count = len(episodes)
    if count < MIN_EPISODES:
        raise ValueError(f"need at least 2 episodes (1 train + 1 validation), found {count}")
    num_val = min(count - 1, max(1, round(count * val_fraction)))
    order = np.random.default_rng(seed).permutation(count)
    val_idx = set(order[:num_val].tolist())
    train = [p for i, p in enumerate(episodes) if i not in val_idx]
    val = [p for i, p in enumerate(episodes) if i in val_idx]
    return train, val
