"""Keep the steps of a recording that never finished (``gelloforce dataset salvage``).

A recorder killed mid-episode (SIGKILL of the control process or of ``serve``, a crash)
leaves ``<name>.hdf5.partial``, which every reader refuses, so its steps were lost to
the user; so does a recording the full disk ended (the writer's ``keep``, which stores
why: the salvaged episode's ``interrupted_reason`` says it). The writer flushes every
second and records how many rows the file holds (``rows_flushed``) beside the metadata
the recording began with; this module copies those rows through a normal
:class:`~gelloforce.episode.writer.EpisodeWriter` into ``<name>.hdf5``, labelled
unsuccessful and ``interrupted`` (training skips it; its digests are new and verify),
and removes the partial. A partial that cannot be read, or was written before these
attributes existed, is left where it is and reported.

A partial can also be a complete episode: one whose ``finish`` closed it with its
``complete`` marker and then failed to fsync or rename it
(:class:`~gelloforce.episode.writer.EpisodeNotPublishedError`). Such a file is checked
against its digests and renamed to ``<name>.hdf5`` as it is: every row, its own label
and metadata, not marked interrupted.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gelloforce.episode import checksum, layout
from gelloforce.episode.step import EpisodeStep
from gelloforce.episode.writer import EpisodeWriter, fsync_dir

#: Rows read at a time (bounded memory for long episodes with cameras).
BLOCK_ROWS = 256
#: Metadata the writer adds itself on finish: not carried over from the partial.
_RECOMPUTED = ("success", "num_steps", "duration_s", "measured_rate_hz")


@dataclass(frozen=True)
class SalvageResult:
    partial: Path
    episode: Path | None
    """The episode written (None: nothing could be kept)."""
    steps: int
    reason: str

    def describe(self) -> str:
        if self.episode is None:
            return f"{self.partial}: not salvaged ({self.reason})"
        return f"{self.partial} -> {self.episode.name}: {self.steps} steps kept ({self.reason})"


def partial_files(folder: Path) -> list[Path]:
    """The ``.partial`` files under ``folder`` (not following links)."""
    if not folder.is_dir():
        return []
    found = [
        p
        for suffix in layout.PARTIAL_SUFFIXES
        for p in folder.rglob(f"*{suffix}")
        if p.is_file() and not p.is_symlink()
    ]
    return sorted(found)


def salvage_folder(folder: str | os.PathLike[str]) -> list[SalvageResult]:
    """Salvage every partial under ``folder``; call only when nothing is recording there."""
    return [salvage_partial(p) for p in partial_files(Path(folder))]


def salvage_partial(partial: str | os.PathLike[str]) -> SalvageResult:
    partial = Path(partial)
    suffix = next((s for s in layout.PARTIAL_SUFFIXES if partial.name.endswith(s)), None)
    if suffix is None:
        return SalvageResult(partial, None, 0, "not a .partial file")
    name = partial.name[: -len(suffix)]
    target = partial.with_name(name + layout.EPISODE_SUFFIX)
    try:
        with h5py.File(partial, "r") as file:
            complete = bool(file.attrs.get(layout.ATTR_COMPLETE, False))
            meta_json = file.attrs.get(layout.ATTR_PARTIAL_METADATA)
            rows = int(file.attrs.get(layout.ATTR_ROWS_FLUSHED, 0))
            stored_reason = file.attrs.get(layout.ATTR_KEPT_REASON)
    except (OSError, ValueError) as exc:
        return SalvageResult(partial, None, 0, f"unreadable: {exc}")
    if complete:
        return _publish(partial, target)
    if meta_json is None:
        return SalvageResult(partial, None, 0, "written before partial files could be salvaged")
    if rows == 0:
        return SalvageResult(partial, None, 0, "no step was flushed before the process ended")
    if target.exists():
        return SalvageResult(partial, None, 0, f"{target.name} exists already")
    kept_reason = None if stored_reason is None else _text(stored_reason)
    why = "the recording process ended mid-episode" if kept_reason is None else kept_reason
    moved = partial.with_name(name + layout.INTERRUPTED_SUFFIX)
    os.replace(partial, moved)  # the writer refuses to start beside a partial of its name
    try:
        episode = _copy(moved, partial.parent, name, rows, json.loads(meta_json), kept_reason)
    except Exception as exc:
        os.replace(moved, partial)  # as it was: nothing lost, try again later
        return SalvageResult(partial, None, 0, f"copy failed: {exc}")
    moved.unlink()
    return SalvageResult(partial, episode, rows, why)


def _publish(partial: Path, target: Path) -> SalvageResult:
    """A complete episode left as ``.partial`` (its publication failed): verify it, then
    give it its name, as ``finish`` would have."""
    if target.exists():
        return SalvageResult(partial, None, 0, f"a complete episode; {target.name} exists already")
    try:
        with h5py.File(partial, "r") as file:
            metadata_json = file.attrs[layout.ATTR_METADATA_JSON]
            steps = int(file.attrs[layout.ATTR_NUM_STEPS])
            checksum.verify(file, metadata_json, required=True)
    except checksum.ChecksumMismatch as exc:
        reason = f"a complete episode, but {exc.dataset} is damaged: {exc.reason}"
        return SalvageResult(partial, None, 0, reason)
    except (OSError, KeyError, ValueError) as exc:
        return SalvageResult(partial, None, 0, f"a complete episode, but unreadable: {exc}")
    os.replace(partial, target)
    fsync_dir(partial.parent)
    return SalvageResult(
        partial,
        target,
        steps,
        "a finished episode whose publication had failed, published as it was",
    )


def _copy(
    source: Path,
    folder: Path,
    name: str,
    rows: int,
    meta: dict[str, Any],
    kept_reason: str | None = None,
) -> Path:
    dof = int(meta["dof"])
    effort_dof = int(meta.get("effort_dof", dof - 1))
    cameras = {cam: (int(h), int(w)) for cam, (h, w) in (meta.get("cameras") or {}).items()}
    base = {k: v for k, v in meta.items() if k not in _RECOMPUTED}
    with h5py.File(source, "r") as file:
        has_true = layout.TAU_EXT_TRUE in file
        has_env = layout.ENV_STATE in file
        writer = EpisodeWriter(folder, name, cameras, dof, base, effort_dof=effort_dof)
        try:
            for start in range(0, rows, BLOCK_ROWS):
                stop = min(start + BLOCK_ROWS, rows)
                block = {path: np.asarray(file[path][start:stop]) for path in _paths(cameras)}
                true = np.asarray(file[layout.TAU_EXT_TRUE][start:stop]) if has_true else None
                env = np.asarray(file[layout.ENV_STATE][start:stop]) if has_env else None
                for i in range(stop - start):
                    writer.append(_step(block, i, effort_dof, cameras, true, env))
            why = kept_reason or "the recording process ended before the episode was stopped"
            return writer.finish(
                False,
                {
                    "interrupted": True,
                    "interrupted_reason": f"{why}; its first {rows} steps were kept",
                    "salvaged_steps": rows,
                },
            )
        except BaseException:
            writer.discard()
            raise


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _paths(cameras: dict[str, tuple[int, int]]) -> list[str]:
    vectors = [
        layout.QPOS,
        layout.QVEL,
        layout.EFFORT,
        layout.ACTION,
        layout.FOLLOWER_QPOS,
        layout.FOLLOWER_QVEL,
        layout.LEADER_PRESENT_CURRENT,
        layout.LEADER_GOAL_CURRENT,
        layout.LEADER_TORQUE,
        layout.TIMESTAMP,
    ]
    return vectors + [f"{layout.IMAGES_GROUP}/{cam}" for cam in cameras]


def _step(
    block: dict[str, np.ndarray],
    i: int,
    effort_dof: int,
    cameras: dict[str, tuple[int, int]],
    true: np.ndarray | None,
    env: np.ndarray | None,
) -> EpisodeStep:
    return EpisodeStep(
        qpos=block[layout.QPOS][i],
        qvel=block[layout.QVEL][i],
        tau_ext_nm=block[layout.EFFORT][i][:effort_dof],  # stored zero-padded to dof
        action=block[layout.ACTION][i],
        follower_qpos=block[layout.FOLLOWER_QPOS][i],
        follower_qvel=block[layout.FOLLOWER_QVEL][i],
        leader_present_current_ma=block[layout.LEADER_PRESENT_CURRENT][i],
        leader_goal_current_ma=block[layout.LEADER_GOAL_CURRENT][i],
        leader_torque_nm=block[layout.LEADER_TORQUE][i],
        timestamp_s=float(block[layout.TIMESTAMP][i]),
        images={cam: block[f"{layout.IMAGES_GROUP}/{cam}"][i] for cam in cameras},
        tau_ext_true_nm=None if true is None else true[i][:effort_dof],
        env_state=None if env is None else env[i],
    )
