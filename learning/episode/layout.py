"""Where each field lives in an episode file, and how episode files are named.

The first five paths are the layout the original ACT code (``record_sim_episodes.py`` /
``utils.py`` of tonyzhaozhao/act) reads, so its loader opens our files unchanged (only
the file suffix differs: ``.h5`` instead of ``.hdf5``). Everything else is extra and
lives outside ``/observations`` where it cannot confuse that loader.
"""

from __future__ import annotations

import re
from pathlib import Path

#: Suffix of a finished episode; a file only gets it by an atomic rename after fsync.
EPISODE_SUFFIX = ".h5"
#: Suffix of an episode being written (or left behind by a killed recorder).
PARTIAL_SUFFIX = ".h5.partial"
#: Episode files are ``episode_<index>.h5`` unless the caller names them.
EPISODE_PREFIX = "episode_"

QPOS = "/observations/qpos"  # (T, dof) leader joints (rad) + gripper fraction
QVEL = "/observations/qvel"  # (T, dof) leader joint velocities (rad/s)
EFFORT = "/observations/effort"  # (T, dof) follower tau_ext (Nm), gripper column 0
IMAGES_GROUP = "/observations/images"  # /observations/images/<camera> (T, H, W, 3) uint8
ACTION = "/action"  # (T, dof) leader joint targets

FOLLOWER_QPOS = "/follower/qpos"  # (T, dof) follower joints (rad) + gripper
FOLLOWER_QVEL = "/follower/qvel"  # (T, dof)
TAU_EXT_TRUE = "/follower/tau_ext_true_nm"  # (T, dof) optional: simulation ground truth
LEADER_CURRENT = "/leader/current_ma"  # (T, dof) commanded goal current (mA)
LEADER_TORQUE = "/leader/torque_nm"  # (T, dof) feedback torque tau_l (Nm)
TIMESTAMP = "/timestamp_s"  # (T,) seconds since the episode started
ENV_STATE = "/task/env_state"  # (T, n) optional, simulation: the task objects' state

#: Root attributes written by every episode. ``complete`` is written last of all.
ATTR_COMPLETE = "complete"
ATTR_METADATA_JSON = "metadata_json"
ATTR_NUM_STEPS = "num_steps"
ATTR_SUCCESS = "success"
ATTR_FORMAT_VERSION = "format_version"
#: 2 added the content checksums (``sha256_json``, learning/episode/checksum.py).
FORMAT_VERSION = 2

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
    if not _NAME_RE.match(episode) or episode.endswith((EPISODE_SUFFIX, ".partial")):
        raise ValueError(
            f"invalid episode name {episode!r}: use letters, digits, '_', '-', '.', "
            "no path separators and no suffix"
        )
    return episode


def sort_key(path: Path) -> tuple[int, int, str]:
    """Order ``episode_2`` before ``episode_10`` (numeric), other names after, by name."""
    stem = path.name.removesuffix(PARTIAL_SUFFIX).removesuffix(EPISODE_SUFFIX)
    match = _INDEX_RE.match(stem)
    if match:
        return (0, int(match.group(1)), stem)
    return (1, 0, stem)
