"""Where each field lives in an episode file, and how episode files are named.

The first five paths are the layout the original ACT code (``record_sim_episodes.py`` /
``utils.py`` of tonyzhaozh/act) reads, and the files are named as it opens them
(``episode_<i>.hdf5``), so its loader reads our datasets as recorded. Everything else is
extra and lives outside ``/observations`` where it cannot confuse that loader.

Datasets recorded before the switch to ``.hdf5`` (``episode_<i>.h5``) are still read:
every reader lists both suffixes; the writer only ever writes ``.hdf5``.
"""

from __future__ import annotations

import re
from pathlib import Path

#: Suffix of a finished episode; a file only gets it by an atomic rename after fsync.
EPISODE_SUFFIX = ".hdf5"
#: The suffix of datasets recorded before the writer used ACT's name; still read.
LEGACY_EPISODE_SUFFIX = ".h5"
#: Every suffix a finished episode may have, the current one first.
EPISODE_SUFFIXES = (EPISODE_SUFFIX, LEGACY_EPISODE_SUFFIX)
#: Suffix of an episode being written (or left behind by a killed recorder).
PARTIAL_SUFFIX = ".hdf5.partial"
#: Every suffix a partial episode may have, the current one first.
PARTIAL_SUFFIXES = (PARTIAL_SUFFIX, LEGACY_EPISODE_SUFFIX + ".partial")
#: Episode files are ``episode_<index>.hdf5`` unless the caller names them.
EPISODE_PREFIX = "episode_"

QPOS = "/observations/qpos"  # (T, dof) leader joints (rad) + gripper fraction
QVEL = "/observations/qvel"  # (T, dof) leader joint velocities (rad/s)
EFFORT = "/observations/effort"  # (T, dof) follower tau_ext (Nm), gripper column 0
IMAGES_GROUP = "/observations/images"  # /observations/images/<camera> (T, H, W, 3) uint8
ACTION = "/action"  # (T, dof) leader joint targets

FOLLOWER_QPOS = "/follower/qpos"  # (T, dof) follower joints (rad) + gripper
FOLLOWER_QVEL = "/follower/qvel"  # (T, dof)
TAU_EXT_TRUE = "/follower/tau_ext_true_nm"  # (T, dof) optional: simulation ground truth
LEADER_PRESENT_CURRENT = "/leader/present_current_ma"  # (T, dof) Present Current read (mA)
LEADER_GOAL_CURRENT = "/leader/goal_current_ma"  # (T, dof) goal current written (mA)
#: Format 2 and earlier: one current, which was the Present Current read at the start of
#: each tick (documented then as the goal current). Read as ``leader_present_current_ma``.
LEGACY_LEADER_CURRENT = "/leader/current_ma"
LEADER_TORQUE = "/leader/torque_nm"  # (T, dof) feedback torque tau_l (Nm)
TIMESTAMP = "/timestamp_s"  # (T,) seconds since the episode started
ENV_STATE = "/task/env_state"  # (T, n) optional, simulation: the task objects' state

#: Root attributes written by every episode. ``complete`` is written last of all.
ATTR_COMPLETE = "complete"
ATTR_METADATA_JSON = "metadata_json"
ATTR_NUM_STEPS = "num_steps"
ATTR_SUCCESS = "success"
ATTR_FORMAT_VERSION = "format_version"
#: In a ``.partial`` only: the episode's metadata as the recording began, and how many
#: rows were flushed to the file (what :mod:`gelloforce.episode.salvage` can keep).
ATTR_PARTIAL_METADATA = "partial_metadata_json"
ATTR_ROWS_FLUSHED = "rows_flushed"
#: In a ``.partial`` a writer ended on purpose (``EpisodeWriter.keep``: a full disk): why,
#: which the salvaged episode's ``interrupted_reason`` says.
ATTR_KEPT_REASON = "kept_reason"
#: Suffix of a salvaged ``.partial`` while its steps are copied into an episode.
INTERRUPTED_SUFFIX = ".hdf5.interrupted"
#: 2 added the content checksums (``sha256_json``, episode/checksum.py); 3 records the
#: leader's present and goal currents apart (2 had only the present one, misnamed).
FORMAT_VERSION = 3

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_INDEX_RE = re.compile(rf"^{EPISODE_PREFIX}(\d+)$")


def episode_name(episode: int | str) -> str:
    """Return the file stem for an episode index (``episode_7``) or a validated name."""
    if isinstance(episode, bool):
        raise TypeError("episode must be an index (int) or a name (str), not bool")
    if isinstance(episode, int):
        if episode < 0:
            raise ValueError(f"episode index must be >= 0, got {episode}")
        return f"{EPISODE_PREFIX}{episode}"
    if not _NAME_RE.match(episode) or episode.endswith((*EPISODE_SUFFIXES, ".partial")):
        raise ValueError(
            f"invalid episode name {episode!r}: use letters, digits, '_', '-', '.', "
            "no path separators and no suffix"
        )
    return episode


def sort_key(path: Path) -> tuple[int, int, str]:
    """Order ``episode_2`` before ``episode_10`` (numeric), other names after, by name."""
    stem = strip_suffix(path.name)
    match = _INDEX_RE.match(stem)
    if match:
        return (0, int(match.group(1)), stem)
    return (1, 0, stem)


def strip_suffix(name: str) -> str:
    """``episode_3.hdf5``, ``episode_3.h5``, ``episode_3.hdf5.partial`` -> ``episode_3``."""
    for suffix in (*PARTIAL_SUFFIXES, *EPISODE_SUFFIXES):
        if name.endswith(suffix):
            return name.removesuffix(suffix)
    return name


def episode_files(directory: Path, *, partial: bool = False) -> list[Path]:
    """Files in ``directory`` with a finished (or, with ``partial``, an in-progress)
    episode suffix, current and legacy, in index order."""
    suffixes = PARTIAL_SUFFIXES if partial else EPISODE_SUFFIXES
    found = {p for suffix in suffixes for p in directory.glob(f"*{suffix}") if p.is_file()}
    return sorted(found, key=sort_key)
