"""Feature statistics in LeRobot's stats.json layout.

Each feature gets ``min``, ``max``, ``mean``, ``std`` (per column), ``count`` (frames, as a
one-element list) and the quantiles ``q01 q10 q50 q90 q99`` that LeRobot 0.4's quantile
normalisation reads. Images are per channel, in [0, 1], shaped (3, 1, 1); their statistics
come from exact 256-bin histograms, so the whole dataset's figures are exact too.
"""

from __future__ import annotations

import numpy as np

from gelloforce.learning.lerobot_format.schema import QUANTILE_KEYS, QUANTILES


def vector_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of (N, d) or (N,) values, over the frames."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None]
    stats = {
        "min": array.min(axis=0),
        "max": array.max(axis=0),
        "mean": array.mean(axis=0),
        "std": array.std(axis=0),
        "count": np.array([array.shape[0]]),
    }
    for key, q in zip(QUANTILE_KEYS, np.quantile(array, QUANTILES, axis=0), strict=True):
        stats[key] = q
    return stats


class ImageHistogram:
    """Per-channel value counts of uint8 RGB frames, summed over episodes."""

    def __init__(self) -> None:
        self.counts = np.zeros((3, 256), dtype=np.int64)
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        """Add (T, H, W, 3) uint8 frames."""
        flat = frames.reshape(-1, 3)
        for c in range(3):
            self.counts[c] += np.bincount(flat[:, c], minlength=256)
        self.frames += int(frames.shape[0])

    def merge(self, other: ImageHistogram) -> None:
        self.counts += other.counts
        self.frames += other.frames

    def stats(self) -> dict[str, np.ndarray]:
        levels = np.arange(256, dtype=np.float64) / 255.0
        total = self.counts.sum(axis=1).astype(np.float64)
        mean = (self.counts * levels).sum(axis=1) / total
        var = (self.counts * (levels - mean[:, None]) ** 2).sum(axis=1) / total
        present = self.counts > 0
        low = np.array([levels[np.argmax(p)] for p in present])
        high = np.array([levels[255 - np.argmax(p[::-1])] for p in present])
        cdf = np.cumsum(self.counts, axis=1) / total[:, None]

        def channel(values: np.ndarray) -> np.ndarray:
            return np.asarray(values, dtype=np.float64).reshape(3, 1, 1)

        stats = {
            "min": channel(low),
            "max": channel(high),
            "mean": channel(mean),
            "std": channel(np.sqrt(var)),
            "count": np.array([self.frames]),
        }
        for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
            stats[key] = channel(np.array([levels[np.searchsorted(cdf[c], q)] for c in range(3)]))
        return stats


def to_json(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, list[object]]]:
    return {key: {k: np.asarray(v).tolist() for k, v in s.items()} for key, s in stats.items()}


def flat_episode_columns(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, list[object]]:
    """``stats/<feature>/<stat>`` columns of one episode row, as LeRobot writes them."""
    return {
        f"stats/{key}/{name}": np.asarray(value).tolist()
        for key, feature_stats in stats.items()
        for name, value in feature_stats.items()
    }
