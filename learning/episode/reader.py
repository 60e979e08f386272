"""Read finished episodes; refuse partial or unmarked files instead of half-reading them."""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from learning.episode import layout

log = logging.getLogger(__name__)


class IncompleteEpisodeError(ValueError):
    """The file is a partial recording (or not an episode): never train on it."""


@dataclass(frozen=True)
class Episode:
    """One demonstration in memory. Arrays are (T, dof) float32 unless noted."""

    path: Path
    qpos: np.ndarray
    qvel: np.ndarray
    effort: np.ndarray
    """tau_ext (Nm), zero-padded from ``effort_dof`` to ``dof`` columns."""
    action: np.ndarray
    follower_qpos: np.ndarray
    follower_qvel: np.ndarray
    leader_current_ma: np.ndarray
    leader_torque_nm: np.ndarray
    timestamp_s: np.ndarray
    """(T,) float64."""
    metadata: dict[str, Any]
    images: dict[str, np.ndarray] = field(default_factory=dict)
    """Camera -> (T, H, W, 3) uint8; empty when loaded with ``load_images=False``."""
    tau_ext_true_nm: np.ndarray | None = None
    env_state: np.ndarray | None = None
    """(T, n) the task objects' state (simulated episodes recorded with it), or None."""

    @property
    def num_steps(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def success(self) -> bool:
        return bool(self.metadata.get("success", False))

    @property
    def effort_dof(self) -> int:
        """Measured torque columns (the rest of ``effort`` is padding)."""
        return int(self.metadata.get("effort_dof", self.effort.shape[1]))


def check_complete(file: h5py.File, path: Path) -> None:
    """Raise :class:`IncompleteEpisodeError` unless ``file`` is a finished episode."""
    if path.name.endswith(layout.PARTIAL_SUFFIX):
        raise IncompleteEpisodeError(f"{path} is a partial recording (killed or still running)")
    if not bool(file.attrs.get(layout.ATTR_COMPLETE, False)):
        raise IncompleteEpisodeError(f"{path} has no complete=True marker; not a finished episode")


def read_metadata(file: h5py.File) -> dict[str, Any]:
    """The episode's metadata dictionary, as the writer stored it."""
    return json.loads(file.attrs[layout.ATTR_METADATA_JSON])


def load_episode(path: str | os.PathLike[str], *, load_images: bool = True) -> Episode:
    """Load a finished episode.

    Raises:
        IncompleteEpisodeError: ``path`` is a ``.partial`` file or lacks the marker.
        FileNotFoundError: no such file.
    """
    path = Path(path)
    if path.name.endswith(layout.PARTIAL_SUFFIX):
        # A recording in progress or one killed mid-write: never read it as an episode,
        # and do not even try to open it (a killed writer can leave a broken header).
        raise IncompleteEpisodeError(
            f"{path} is an unfinished recording (.partial), not an episode"
        )
    if not path.exists():
        raise FileNotFoundError(f"no episode file {path}")
    try:
        file = h5py.File(path, "r")
    except OSError as exc:
        raise IncompleteEpisodeError(f"{path} is not a readable HDF5 episode ({exc})") from None
    with file:
        check_complete(file, path)

        def read(name: str) -> np.ndarray:
            return np.asarray(file[name][()])

        images: dict[str, np.ndarray] = {}
        if load_images and layout.IMAGES_GROUP in file:
            for cam in file[layout.IMAGES_GROUP]:
                images[cam] = read(f"{layout.IMAGES_GROUP}/{cam}")
        return Episode(
            path=path,
            qpos=read(layout.QPOS),
            qvel=read(layout.QVEL),
            effort=read(layout.EFFORT),
            action=read(layout.ACTION),
            follower_qpos=read(layout.FOLLOWER_QPOS),
            follower_qvel=read(layout.FOLLOWER_QVEL),
            leader_current_ma=read(layout.LEADER_CURRENT),
            leader_torque_nm=read(layout.LEADER_TORQUE),
            timestamp_s=read(layout.TIMESTAMP),
            metadata=read_metadata(file),
            images=images,
            tau_ext_true_nm=read(layout.TAU_EXT_TRUE) if layout.TAU_EXT_TRUE in file else None,
            env_state=read(layout.ENV_STATE) if layout.ENV_STATE in file else None,
        )


def _is_complete(path: Path) -> bool:
    try:
        with h5py.File(path, "r") as file:
            check_complete(file, path)
    except (OSError, IncompleteEpisodeError) as exc:
        log.warning("skipping %s: %s", path, exc)
        return False
    return True


def list_episodes(directory: str | os.PathLike[str]) -> list[Path]:
    """Finished episodes in ``directory``, in index order.

    ``.partial`` files are never listed (see :func:`list_partial_episodes`); an ``.h5``
    without the completion marker or that HDF5 cannot open is skipped with a warning.
    """
    root = Path(directory)
    if not root.is_dir():
        raise FileNotFoundError(f"dataset directory {root} does not exist")
    candidates = sorted(root.glob(f"*{layout.EPISODE_SUFFIX}"), key=layout.sort_key)
    return [p for p in candidates if _is_complete(p)]


def list_partial_episodes(directory: str | os.PathLike[str]) -> list[Path]:
    """Partial recordings (in progress, or left by a killed recorder) in ``directory``."""
    root = Path(directory)
    return sorted(root.glob(f"*{layout.PARTIAL_SUFFIX}"), key=layout.sort_key)


def list_invalid_episodes(directory: str | os.PathLike[str]) -> list[Path]:
    """``.h5`` files that are not finished episodes (no marker, unreadable)."""
    root = Path(directory)
    complete = set(list_episodes(root))
    return [p for p in sorted(root.glob(f"*{layout.EPISODE_SUFFIX}")) if p not in complete]


def next_episode_index(directory: str | os.PathLike[str]) -> int:
    """The first ``episode_<i>`` index not taken by a finished or partial file."""
    root = Path(directory)
    taken = set()
    for path in list(root.glob(f"*{layout.EPISODE_SUFFIX}")) + list_partial_episodes(root):
        kind, index, _stem = layout.sort_key(path)
        if kind == 0:
            taken.add(index)
    return max(taken, default=-1) + 1
