"""A LeRobotDataset v3.0 directory -> gelloforce episodes (``gelloforce dataset import``).

Each LeRobot episode becomes one ``episode_<i>.hdf5`` written by the real
:class:`~episode.writer.EpisodeWriter`. ``observation.state`` becomes the
follower's joints (the state ACT reads), ``action`` the action, ``observation.effort`` (if
there is one) tau_ext, and each ``video`` or ``image`` feature a camera. A dataset this
project exported also carries its ``gelloforce.*`` columns and per-episode metadata, which
restore the episodes as they were. For any other dataset the fields LeRobot has no
counterpart for are filled in and named in the episode's ``lerobot_import.filled``
metadata: the leader's joints are taken to be the action (the leader's targets), the
velocities, leader current and torque are zero, and without ``observation.effort`` the
torques are zero and ``effort_recorded`` is false: train such episodes with
``--inputs position``.
"""

from __future__ import annotations

import io
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from gelloforce.episode import layout as episode_layout
from gelloforce.episode.metadata import RESERVED_KEYS
from gelloforce.episode.step import EpisodeStep
from gelloforce.episode.writer import EpisodeWriter
from gelloforce.learning.lerobot_format import schema
from gelloforce.learning.lerobot_format.common import (
    LeRobotFormatError,
    atomic_directory,
    check_distinct,
    column_array,
    read_json,
    read_parquet,
)
from gelloforce.learning.lerobot_format.video import read_frames

log = logging.getLogger(__name__)

#: Metadata the writer derives itself (or from its arguments); never passed back in.
_WRITER_KEYS = RESERVED_KEYS | {"dof", "effort_dof", "cameras"}


@dataclass(frozen=True)
class ImportSummary:
    out: Path
    episodes: int
    frames: int
    cameras: tuple[str, ...]
    effort: bool
    """Whether the dataset had ``observation.effort`` (else: position-only training)."""
    gelloforce_export: bool
    """Whether it was written by ``gelloforce dataset export`` (restored exactly)."""


def _camera_name(key: str) -> str:
    name = key.removeprefix(schema.IMAGE_PREFIX)
    if name == key:
        name = key.removeprefix("observation.")
    name = name.replace("/", "_")
    episode_layout.episode_name(name)  # same character rules as the writer's
    return name


class _Dataset:
    """The parts of a v3.0 dataset the import reads, checked as they are opened."""

    def __init__(self, root: Path) -> None:
        if not root.is_dir():
            raise FileNotFoundError(f"{root} is not a directory")
        self.root = root
        self.info = read_json(root / schema.INFO_PATH)
        version = str(self.info.get("codebase_version", ""))
        if version != schema.CODEBASE_VERSION:
            raise LeRobotFormatError(
                f"{root / schema.INFO_PATH}: codebase_version {version!r}; only "
                f"{schema.CODEBASE_VERSION} is read (convert older datasets with LeRobot's "
                "convert_dataset_v21_to_v30 first)"
            )
        try:
            self.fps = int(self.info["fps"])
            self.features: dict[str, dict[str, Any]] = dict(self.info["features"])
            self.data_path = str(self.info["data_path"])
            self.video_path = self.info.get("video_path")
        except (KeyError, TypeError, ValueError) as exc:
            raise LeRobotFormatError(f"{root / schema.INFO_PATH}: missing or bad {exc}") from None
        for key in (schema.STATE, schema.ACTION):
            if key not in self.features:
                raise LeRobotFormatError(
                    f"{root / schema.INFO_PATH}: no {key!r} feature (features: "
                    f"{sorted(self.features)})"
                )
        self.cameras = {
            key: _camera_name(key)
            for key, ft in self.features.items()
            if ft.get("dtype") in ("video", "image")
        }
        self.tasks = self._read_tasks()
        self.episodes = self._read_episodes()
        self._data_cache: tuple[Path, pa.Table] | None = None

    def _read_tasks(self) -> dict[int, str]:
        path = self.root / schema.TASKS_PATH
        table = read_parquet(path)
        names = table.column_names
        text = next(
            (c for c in ("task", "__index_level_0__") if c in names),
            next((c for c in names if pa.types.is_string(table.schema.field(c).type)), None),
        )
        if "task_index" not in names or text is None:
            raise LeRobotFormatError(f"{path}: expected a task column and 'task_index'")
        return dict(
            zip(
                table.column("task_index").to_pylist(),
                table.column(text).to_pylist(),
                strict=True,
            )
        )

    def _read_episodes(self) -> list[dict[str, Any]]:
        directory = self.root / schema.EPISODES_DIR
        files = sorted(directory.glob("*/*.parquet"))
        if not files:
            raise LeRobotFormatError(f"{directory} holds no episodes parquet file")
        rows: list[dict[str, Any]] = []
        for path in files:
            try:
                names = pq.ParquetFile(path).schema_arrow.names
            except (OSError, pa.ArrowException) as exc:
                raise LeRobotFormatError(f"{path} is not a readable parquet file ({exc})") from None
            wanted = [n for n in names if not n.startswith("stats/")]
            rows.extend(read_parquet(path, columns=wanted).to_pylist())
        needed = ("episode_index", "length", "dataset_from_index", "dataset_to_index")
        for row in rows:
            missing = [k for k in needed if k not in row]
            if missing:
                raise LeRobotFormatError(f"{directory}: episode rows lack columns {missing}")
        return sorted(rows, key=lambda r: int(r["episode_index"]))

    def frames_of(self, row: dict[str, Any]) -> pa.Table:
        """The data rows of one episode, in frame order."""
        path = self.root / self.data_path.format(
            chunk_index=int(row.get("data/chunk_index", 0)),
            file_index=int(row.get("data/file_index", 0)),
        )
        if self._data_cache is None or self._data_cache[0] != path:
            self._data_cache = (path, read_parquet(path))
        table = self._data_cache[1]
        try:
            table = table.filter(pc.equal(table.column("episode_index"), row["episode_index"]))
            if "frame_index" in table.column_names:
                table = table.sort_by("frame_index")
        except (KeyError, pa.ArrowException) as exc:
            raise LeRobotFormatError(f"{path}: cannot select episode rows ({exc})") from None
        if table.num_rows != int(row["length"]):
            raise LeRobotFormatError(
                f"{path}: episode {row['episode_index']} has {table.num_rows} frames, its "
                f"episodes row says {row['length']}"
            )
        return table

    def images_of(self, key: str, row: dict[str, Any], frames: pa.Table) -> np.ndarray:
        """(T, H, W, 3) uint8 frames of one camera for one episode."""
        length = int(row["length"])
        if self.features[key]["dtype"] == "image":
            return self._embedded_images(key, frames)
        if not self.video_path:
            raise LeRobotFormatError(f"{self.root / schema.INFO_PATH}: no video_path")
        path = self.root / str(self.video_path).format(
            video_key=key,
            chunk_index=int(row.get(f"videos/{key}/chunk_index", 0)),
            file_index=int(row.get(f"videos/{key}/file_index", 0)),
        )
        if not path.is_file():
            raise LeRobotFormatError(f"{path} is missing")
        from_s = float(row.get(f"videos/{key}/from_timestamp", 0.0))
        images: list[np.ndarray | None] = [None] * length
        try:
            for i, image in read_frames(path, from_s, from_s + length / self.fps, self.fps):
                if 0 <= i < length:
                    images[i] = image
        except Exception as exc:  # PyAV raises many error types
            raise LeRobotFormatError(
                f"{path}: cannot decode ({type(exc).__name__}: {exc})"
            ) from None
        missing = [i for i, image in enumerate(images) if image is None]
        if missing:
            raise LeRobotFormatError(
                f"{path}: episode {row['episode_index']} lacks {len(missing)} of {length} "
                f"frames (first missing: {missing[0]})"
            )
        return np.stack(images)  # type: ignore[arg-type]

    def _embedded_images(self, key: str, frames: pa.Table) -> np.ndarray:
        from PIL import Image

        images = []
        for value in frames.column(key).to_pylist():
            if isinstance(value, dict) and value.get("bytes"):
                source: io.BytesIO | Path = io.BytesIO(value["bytes"])
            elif isinstance(value, dict) and value.get("path"):
                source = self.root / value["path"]
            else:
                raise LeRobotFormatError(f"{self.root}: image feature {key!r} has an empty row")
            with Image.open(source) as image:
                images.append(np.asarray(image.convert("RGB"), dtype=np.uint8))
        return np.stack(images)


def import_lerobot(
    data: str | os.PathLike[str], out: str | os.PathLike[str], *, overwrite: bool = False
) -> ImportSummary:
    """Write every episode of the LeRobot v3.0 dataset ``data`` as gelloforce episodes.

    Raises:
        FileNotFoundError: ``data`` is not a directory.
        FileExistsError: ``out`` exists and not ``overwrite``.
        LeRobotFormatError: ``data`` is not a readable v3.0 dataset (the message names the
            file), or its features do not fit an episode.
    """
    check_distinct(data, out)
    dataset = _Dataset(Path(data))
    if not dataset.episodes:
        raise LeRobotFormatError(f"{data} has no episodes")
    exported = schema.EP_METADATA_JSON in dataset.episodes[0]
    frames = 0
    with atomic_directory(out, overwrite=overwrite) as root:
        for row in dataset.episodes:
            frames += _import_episode(dataset, row, root)
    return ImportSummary(
        Path(out),
        len(dataset.episodes),
        frames,
        tuple(dataset.cameras.values()),
        schema.EFFORT in dataset.features,
        exported,
    )


def _import_episode(dataset: _Dataset, row: dict[str, Any], root: Path) -> int:
    table = dataset.frames_of(row)
    where = dataset.root / dataset.data_path

    def column(name: str) -> np.ndarray | None:
        if name not in table.column_names:
            return None
        return column_array(table, name, where).astype(np.float64)

    state, action = column(schema.STATE), column(schema.ACTION)
    assert state is not None and action is not None  # checked in _Dataset
    if state.ndim != 2 or action.ndim != 2 or state.shape[1] != action.shape[1]:
        raise LeRobotFormatError(
            f"{where}: {schema.STATE} {state.shape} and {schema.ACTION} {action.shape} must be "
            "(T, dof) of one width (gelloforce stores state and action with the same joints)"
        )
    n, dof = action.shape
    filled: list[str] = []

    def extra(key: str, default: np.ndarray | None, label: str) -> np.ndarray | None:
        value = column(key)
        if value is None and default is not None:
            filled.append(label)
        return default if value is None else value

    zeros = np.zeros((n, dof))
    effort = column(schema.EFFORT)
    effort_recorded = effort is not None
    if effort is None:
        effort = np.zeros((n, dof - 1 if dof > 1 else 1))
        filled.append("tau_ext_nm")
    if effort.shape[1] > dof:
        raise LeRobotFormatError(
            f"{where}: {schema.EFFORT} has {effort.shape[1]} columns, more than the {dof} joints"
        )
    present_current = column("gelloforce.leader_present_current_ma")
    if present_current is None:  # an export of format 2 or earlier, or not ours
        present_current = extra(schema.LEGACY_LEADER_CURRENT, zeros, "leader_present_current_ma")
    arrays: dict[str, np.ndarray | None] = {
        "qpos": extra("gelloforce.leader_qpos", action, "qpos (= action)"),
        "qvel": extra("gelloforce.leader_qvel", zeros, "qvel"),
        "tau_ext_nm": effort,
        "action": action,
        "follower_qpos": state,
        "follower_qvel": extra("gelloforce.follower_qvel", zeros, "follower_qvel"),
        "leader_present_current_ma": present_current,
        "leader_goal_current_ma": extra(
            "gelloforce.leader_goal_current_ma", zeros, "leader_goal_current_ma"
        ),
        "leader_torque_nm": extra("gelloforce.leader_torque_nm", zeros, "leader_torque_nm"),
        "tau_ext_true_nm": column("gelloforce.tau_ext_true_nm"),
        "env_state": column("gelloforce.env_state"),
    }
    if arrays["tau_ext_true_nm"] is not None:  # stored padded like effort
        arrays["tau_ext_true_nm"] = arrays["tau_ext_true_nm"][:, : effort.shape[1]]
    timestamps = column(schema.TIMESTAMP_S)
    if timestamps is None:
        timestamps = column("timestamp")
    if timestamps is None:
        timestamps = np.arange(n) / dataset.fps
    timestamps = timestamps.reshape(n)
    images = {camera: dataset.images_of(key, row, table) for key, camera in dataset.cameras.items()}
    metadata, success, name = _metadata(dataset, row, filled, effort_recorded)
    cameras = {camera: (frames.shape[1], frames.shape[2]) for camera, frames in images.items()}
    try:
        with EpisodeWriter(
            root, name, cameras, dof, metadata, effort_dof=int(effort.shape[1])
        ) as writer:
            for t in range(n):
                writer.append(
                    EpisodeStep(
                        **{k: None if v is None else v[t] for k, v in arrays.items()},  # type: ignore[arg-type]  # the optional ones are None
                        timestamp_s=float(timestamps[t]),
                        images={camera: frames[t] for camera, frames in images.items()},
                    )
                )
            writer.finish(success=success)
    except ValueError as exc:  # a row the writer refuses: wrong width, NaN, time going back
        raise LeRobotFormatError(
            f"{where}: episode {row['episode_index']} does not fit an episode file ({exc})"
        ) from None
    return n


def _metadata(
    dataset: _Dataset, row: dict[str, Any], filled: list[str], effort_recorded: bool
) -> tuple[dict[str, object], bool, str]:
    """(metadata, success, episode file stem) of one imported episode."""
    source = {"format": f"lerobot {schema.CODEBASE_VERSION}", "episode_index": row["episode_index"]}
    stored = row.get(schema.EP_METADATA_JSON)
    metadata: dict[str, object]
    if stored:
        try:
            metadata = json.loads(stored)
        except ValueError as exc:
            raise LeRobotFormatError(
                f"{dataset.root / schema.EPISODES_DIR}: episode {row['episode_index']}: "
                f"bad {schema.EP_METADATA_JSON} ({exc})"
            ) from None
        success = bool(metadata.get("success", True))
        name = str(row.get(schema.EP_SOURCE) or "").removesuffix(episode_layout.EPISODE_SUFFIX)
    else:
        tasks = row.get("tasks") or []
        instruction = str(tasks[0]) if tasks else "unknown task"
        metadata = {
            "task": schema.task_for(instruction),
            "task_instruction": instruction,
            "rate_hz": float(dataset.fps),
            "success_label": "assumed: LeRobot datasets record no success label",
        }
        if len(tasks) > 1:
            metadata["task_instructions"] = [str(t) for t in tasks]
        if dataset.info.get("robot_type"):
            metadata["robot_type"] = str(dataset.info["robot_type"])
        success = True
        name = ""
    metadata = {k: v for k, v in metadata.items() if k not in _WRITER_KEYS}
    if not effort_recorded:
        metadata["effort_recorded"] = False
    metadata["lerobot_import"] = {**source, "filled": filled} if filled else source
    try:
        name = episode_layout.episode_name(name) if name else ""
    except ValueError:
        name = ""
    if not name:
        name = episode_layout.episode_name(int(row["episode_index"]))
    return metadata, success, name
