"""Read finished episodes; refuse partial or unmarked files instead of half-reading them."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gelloforce.episode import checksum, layout
from gelloforce.episode.metadata import rows_rate_hz

log = logging.getLogger(__name__)


class IncompleteEpisodeError(ValueError):
    """The file is a partial recording (or not an episode): never train on it."""


class DamagedEpisodeError(IncompleteEpisodeError):
    """A finished episode whose bytes changed since it was written (checksum or HDF5 error).

    The message is one line naming the file and the dataset, e.g.
    ``data/nut/episode_3.hdf5: dataset /observations/images/wrist is damaged: ...``.
    """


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
    leader_present_current_ma: np.ndarray
    """Present Current read at the start of each tick (mA)."""
    leader_torque_nm: np.ndarray
    timestamp_s: np.ndarray
    """(T,) float64."""
    metadata: dict[str, Any]
    images: dict[str, np.ndarray] = field(default_factory=dict)
    """Camera -> (T, H, W, 3) uint8; empty when loaded with ``load_images=False``."""
    tau_ext_true_nm: np.ndarray | None = None
    env_state: np.ndarray | None = None
    """(T, n) the task objects' state (simulated episodes recorded with it), or None."""
    leader_goal_current_ma: np.ndarray | None = None
    """Goal current written each tick (mA); None in files of format 2 and earlier, which
    did not record it."""

    @property
    def num_steps(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def success(self) -> bool:
        return bool(self.metadata.get("success", False))

    @property
    def effort_dof(self) -> int:
        """Measured torque columns (the rest of ``effort`` is padding)."""
        stored = self.metadata.get("effort_dof")
        return int(self.effort.shape[1] if stored is None else stored)


def check_complete(file: h5py.File, path: Path) -> None:
    """Raise :class:`IncompleteEpisodeError` unless ``file`` is a finished episode."""
    if path.name.endswith(layout.PARTIAL_SUFFIXES):
        raise IncompleteEpisodeError(f"{path} is a partial recording (killed or still running)")
    if not bool(file.attrs.get(layout.ATTR_COMPLETE, False)):
        raise IncompleteEpisodeError(f"{path} has no complete=True marker; not a finished episode")


def read_metadata(file: h5py.File) -> dict[str, Any]:
    """The episode's metadata dictionary, as the writer stored it."""
    return json.loads(file.attrs[layout.ATTR_METADATA_JSON])


def load_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The metadata of a finished episode without reading its arrays (for listings that
    need only seed or success; the data are verified when the episode is loaded)."""
    path = Path(path)
    with h5py.File(path, "r") as file:
        check_complete(file, path)
        return read_metadata(file)


def recorded_rate_hz(paths: Sequence[str | os.PathLike[str]]) -> float | None:
    """The rate of the episodes' rows (:func:`~gelloforce.episode.metadata.rows_rate_hz`
    of each); None when none says. A chunk of ACT actions is that many steps per second,
    so a policy trained on them must be rolled out at that rate; episodes recorded at
    different rates are refused, since one chunk cannot mean two durations."""
    rates: dict[float, str] = {}
    for path in paths:
        rate = rows_rate_hz(load_metadata(path))
        if rate is not None:
            rates.setdefault(rate, Path(path).name)
    if len(rates) > 1:
        named = ", ".join(f"{rate:g} Hz ({name})" for rate, name in sorted(rates.items()))
        raise ValueError(f"the episodes were recorded at different rates: {named}")
    return next(iter(rates), None)


def load_episode(path: str | os.PathLike[str], *, load_images: bool = True) -> Episode:
    """Load a finished episode.

    Raises:
        IncompleteEpisodeError: ``path`` is a ``.partial`` file or lacks the marker.
        FileNotFoundError: no such file.
    """
    path = Path(path)
    if path.name.endswith(layout.PARTIAL_SUFFIXES):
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
        try:
            return _read_episode(file, path, load_images)
        except IncompleteEpisodeError:
            raise
        except Exception as exc:  # h5py reports damage as many error types
            raise DamagedEpisodeError(
                f"{path}: damaged HDF5 structure ({type(exc).__name__}: {exc})"
            ) from None


def verify_episode(path: str | os.PathLike[str]) -> bool:
    """Read every dataset of ``path`` and check it against the stored checksums.

    Returns:
        True if verified, False for an episode written before checksums existed
        (it was still read completely, so HDF5-level damage is found either way).

    Raises:
        DamagedEpisodeError / IncompleteEpisodeError: one line naming file and dataset.
    """
    load_episode(path, load_images=True)
    with h5py.File(path, "r") as file:
        return checksum.has_checksums(file)


def _read_episode(file: h5py.File, path: Path, load_images: bool) -> Episode:
    check_complete(file, path)
    metadata_json = file.attrs[layout.ATTR_METADATA_JSON]
    image_names = [f"{layout.IMAGES_GROUP}/{cam}" for cam in file.get(layout.IMAGES_GROUP, {})]
    # Images that are loaded are checked as they are read; all else is hashed here
    # (images too when they are not loaded: the training set reads them lazily later).
    skip = tuple(image_names) if load_images else ()
    try:
        required = checksum.checksums_required(file.attrs.get(layout.ATTR_FORMAT_VERSION, 1))
        verified = checksum.verify(file, metadata_json, skip=skip, required=required)
    except checksum.ChecksumMismatch as exc:
        raise DamagedEpisodeError(
            f"{path}: dataset {exc.dataset} is damaged: {exc.reason}"
        ) from None
    digests = checksum.stored_digests(file) if verified else {}
    try:
        metadata = json.loads(metadata_json)
    except ValueError as exc:
        raise DamagedEpisodeError(f"{path}: metadata is damaged ({exc})") from None

    def read(name: str) -> np.ndarray:
        try:
            values = np.asarray(file[name][()])
        except Exception as exc:  # OSError, KeyError, ValueError from h5py
            raise DamagedEpisodeError(
                f"{path}: dataset {name} is damaged ({type(exc).__name__}: {exc})"
            ) from None
        if name in digests and name in skip:
            try:
                checksum.check_dataset(file, name, digests[name], values=values)
            except checksum.ChecksumMismatch as exc:
                raise DamagedEpisodeError(
                    f"{path}: dataset {exc.dataset} is damaged: {exc.reason}"
                ) from None
        return values

    images: dict[str, np.ndarray] = {}
    if load_images:
        for name in image_names:
            images[name.rsplit("/", 1)[1]] = read(name)
    return Episode(
        path=path,
        qpos=read(layout.QPOS),
        qvel=read(layout.QVEL),
        effort=read(layout.EFFORT),
        action=read(layout.ACTION),
        follower_qpos=read(layout.FOLLOWER_QPOS),
        follower_qvel=read(layout.FOLLOWER_QVEL),
        leader_present_current_ma=read(
            layout.LEADER_PRESENT_CURRENT
            if layout.LEADER_PRESENT_CURRENT in file
            else layout.LEGACY_LEADER_CURRENT
        ),
        leader_goal_current_ma=(
            read(layout.LEADER_GOAL_CURRENT) if layout.LEADER_GOAL_CURRENT in file else None
        ),
        leader_torque_nm=read(layout.LEADER_TORQUE),
        timestamp_s=read(layout.TIMESTAMP),
        metadata=metadata,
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

    ``.partial`` files are never listed (see :func:`list_partial_episodes`); an episode
    file (``.hdf5``, or a legacy ``.h5``) without the completion marker or that HDF5
    cannot open is skipped with a warning.
    """
    root = Path(directory)
    if not root.is_dir():
        raise FileNotFoundError(f"dataset directory {root} does not exist")
    return [p for p in layout.episode_files(root) if _is_complete(p)]


def list_partial_episodes(directory: str | os.PathLike[str]) -> list[Path]:
    """Partial recordings (in progress, or left by a killed recorder) in ``directory``."""
    root = Path(directory)
    return layout.episode_files(root, partial=True)


def list_invalid_episodes(directory: str | os.PathLike[str]) -> list[Path]:
    """Episode files (``.hdf5``/``.h5``) that are not finished episodes (no marker,
    unreadable)."""
    root = Path(directory)
    complete = set(list_episodes(root))
    return [p for p in layout.episode_files(root) if p not in complete]


def next_episode_index(directory: str | os.PathLike[str]) -> int:
    """The first ``episode_<i>`` index not taken by a finished or partial file."""
    root = Path(directory)
    taken = set()
    for path in layout.episode_files(root) + list_partial_episodes(root):
        kind, index, _stem = layout.sort_key(path)
        if kind == 0:
            taken.add(index)
    return max(taken, default=-1) + 1
