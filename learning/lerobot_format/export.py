"""gelloforce episodes -> a LeRobotDataset v3.0 directory (``gelloforce dataset export``).

Every episode goes, in index order, into one data parquet file and one MP4 per camera,
read one episode at a time (memory stays bounded by the longest episode). The standard
features are ``observation.state`` (follower joints + gripper), ``action`` (leader
targets), ``observation.effort`` (tau_ext, one column per measured joint) and
``observation.images.<camera>``; the rest of the episode (leader joints and velocities,
leader current and torque, the simulator's true contact torques and object state, the
recorded timestamps) is kept under ``gelloforce.*`` and the metadata as JSON in the episodes
table, so :func:`learning.lerobot_format.importer.import_lerobot` restores the episodes.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NotRequired, TypedDict

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gelloforce.control.loop import LoopConfig
from gelloforce.episode.metadata import rows_rate_hz, software_version, to_json
from gelloforce.episode.reader import Episode, list_episodes, load_episode
from gelloforce.learning.lerobot_format import schema
from gelloforce.learning.lerobot_format.common import (
    LeRobotFormatError,
    atomic_directory,
    check_distinct,
    write_json,
)
from gelloforce.learning.lerobot_format.schema import DEFAULT_CRF, DEFAULT_PIX_FMT
from gelloforce.learning.lerobot_format.stats import (
    ImageHistogram,
    flat_episode_columns,
    vector_stats,
)
from gelloforce.learning.lerobot_format.stats import to_json as stats_to_json
from gelloforce.learning.lerobot_format.video import VideoWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExportSummary:
    out: Path
    episodes: int
    frames: int
    fps: int
    cameras: tuple[str, ...]
    tasks: tuple[str, ...]


@dataclass(frozen=True)
class _Layout:
    """What every episode of the dataset must share."""

    dof: int
    effort_dof: int
    cameras: dict[str, tuple[int, int]]
    fps: int
    has_true_tau: bool
    env_width: int
    has_goal_current: bool

    @classmethod
    def of(cls, episode: Episode) -> _Layout:
        meta = episode.metadata
        # The rows' rate, not the loop's: a 500 Hz loop recording at 50 Hz is 50 fps.
        rate = rows_rate_hz(meta) or LoopConfig.rate_hz
        if not math.isclose(rate, round(rate)) or rate < 1:
            raise LeRobotFormatError(
                f"{episode.path}: its rows' rate {rate} Hz is not a whole number; LeRobot "
                "needs integer fps"
            )
        cameras = {name: (int(h), int(w)) for name, (h, w) in meta.get("cameras", {}).items()}
        return cls(
            dof=int(episode.qpos.shape[1]),
            effort_dof=episode.effort_dof,
            cameras=cameras,
            fps=int(round(rate)),
            has_true_tau=episode.tau_ext_true_nm is not None,
            env_width=0 if episode.env_state is None else int(episode.env_state.shape[1]),
            has_goal_current=episode.leader_goal_current_ma is not None,
        )


class _Feature(TypedDict):
    """One entry of info.json's ``features``: the column's dtype, shape and names, and
    for a video the encoding (:meth:`VideoWriter.info`)."""

    dtype: str
    shape: list[int]
    names: list[str] | None
    info: NotRequired[dict[str, int | str | bool | None]]


def _features(layout: _Layout) -> dict[str, _Feature]:
    joints = schema.joint_names(layout.dof, gripper=True)
    torques = schema.joint_names(layout.effort_dof, gripper=False)

    def vector(width: int, names: list[str] | None) -> _Feature:
        return {"dtype": "float32", "shape": [width], "names": names}

    features: dict[str, _Feature] = {
        schema.STATE: vector(layout.dof, joints),
        schema.ACTION: vector(layout.dof, joints),
        schema.EFFORT: vector(layout.effort_dof, torques),
    }
    for camera, (height, width) in layout.cameras.items():
        features[schema.image_key(camera)] = {
            "dtype": "video",
            "shape": [height, width, 3],
            "names": ["height", "width", "channels"],
        }
    for key, attr in schema.EXTRA_FEATURES.items():
        if attr == "tau_ext_true_nm" and not layout.has_true_tau:
            continue
        if attr == "leader_goal_current_ma" and not layout.has_goal_current:
            continue  # recorded before format 3
        if attr == "env_state":
            if layout.env_width:
                names = [f"env_{i}" for i in range(layout.env_width)]
                features[key] = vector(layout.env_width, names)
            continue
        features[key] = vector(layout.dof, joints)
    features[schema.TIMESTAMP_S] = {"dtype": "float64", "shape": [1], "names": None}
    for key, dtype in schema.INDEX_FEATURES.items():
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _check_same(layout: _Layout, episode: Episode, first: _Layout) -> None:
    if layout != first:
        raise LeRobotFormatError(
            f"{episode.path}: layout {layout} differs from the first episode's {first}; "
            "a LeRobot dataset has one feature set"
        )
    missing = set(first.cameras) - set(episode.images)
    if missing:
        raise LeRobotFormatError(f"{episode.path}: no images for cameras {sorted(missing)}")


def _vector_column(values: np.ndarray, dtype: pa.DataType) -> pa.Array:
    values = np.ascontiguousarray(values)
    flat = pa.array(values.reshape(-1), type=dtype)
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def _frame_columns(
    episode: Episode, layout: _Layout, episode_index: int, task_index: int, start: int
) -> dict[str, np.ndarray]:
    n = episode.num_steps
    columns: dict[str, np.ndarray] = {
        schema.STATE: episode.follower_qpos,
        schema.ACTION: episode.action,
        schema.EFFORT: episode.effort[:, : layout.effort_dof],
    }
    for key, attr in schema.EXTRA_FEATURES.items():
        value = getattr(episode, attr)
        if value is not None:
            columns[key] = value
    frame_index = np.arange(n, dtype=np.int64)
    columns[schema.TIMESTAMP_S] = episode.timestamp_s.astype(np.float64)
    columns["timestamp"] = (frame_index / layout.fps).astype(np.float32)
    columns["frame_index"] = frame_index
    columns["episode_index"] = np.full(n, episode_index, dtype=np.int64)
    columns["index"] = start + frame_index
    columns["task_index"] = np.full(n, task_index, dtype=np.int64)
    return columns


def _table(columns: dict[str, np.ndarray], features: dict[str, _Feature]) -> pa.Table:
    arrays = {}
    for key in features:
        if features[key]["dtype"] == "video":
            continue
        values = columns[key]
        dtype = pa.from_numpy_dtype(np.dtype(features[key]["dtype"]))
        if features[key]["shape"] == [1]:
            arrays[key] = pa.array(np.asarray(values, dtype=features[key]["dtype"]), type=dtype)
        else:
            arrays[key] = _vector_column(values.astype(features[key]["dtype"]), dtype)
    return pa.table(arrays)


def _tasks_table(instructions: list[str]) -> pa.Table:
    """meta/tasks.parquet: the instruction is the (pandas) index, ``task_index`` a column,
    as ``pandas.read_parquet`` in LeRobot expects; written with pyarrow alone."""
    import json

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.0.0",
    }
    table = pa.table(
        {
            "task_index": pa.array(range(len(instructions)), type=pa.int64()),
            "task": pa.array(instructions, type=pa.string()),
        }
    )
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def export_lerobot(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    pix_fmt: str = DEFAULT_PIX_FMT,
    crf: int = DEFAULT_CRF,
) -> ExportSummary:
    """Write the finished episodes of ``data`` as a LeRobotDataset v3.0 at ``out``.

    Raises:
        FileNotFoundError: ``data`` is not a directory.
        FileExistsError: ``out`` exists and not ``overwrite``.
        LeRobotFormatError: no episodes, or episodes that do not share one layout.
        IncompleteEpisodeError / DamagedEpisodeError: an episode cannot be read.
    """
    check_distinct(data, out)
    paths = list_episodes(data)
    if not paths:
        raise LeRobotFormatError(f"{data} holds no finished episode_*.hdf5 files")
    with atomic_directory(out, overwrite=overwrite) as root:
        summary = _export(paths, root, pix_fmt=pix_fmt, crf=crf)
    return ExportSummary(Path(out), *summary)


def _export(
    paths: list[Path], root: Path, *, pix_fmt: str, crf: int
) -> tuple[int, int, int, tuple[str, ...], tuple[str, ...]]:
    first: _Layout | None = None
    features: dict[str, _Feature] = {}
    writer: pq.ParquetWriter | None = None
    videos: dict[str, VideoWriter] = {}
    histograms: dict[str, ImageHistogram] = {}
    numeric: dict[str, list[np.ndarray]] = {}
    instructions: list[str] = []
    rows: list[dict[str, object]] = []
    frames = 0
    robot_type = "panda"
    try:
        for episode_index, path in enumerate(paths):
            episode = load_episode(path, load_images=True)
            layout = _Layout.of(episode)
            if first is None:
                first = layout
                meta = episode.metadata
                robot_type = str(meta.get("robot_type") or meta.get("follower") or "panda")
                features = _features(layout)
                for camera, (height, width) in layout.cameras.items():
                    key = schema.image_key(camera)
                    videos[camera] = VideoWriter(
                        root / schema.VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0),
                        layout.fps,
                        height,
                        width,
                        pix_fmt=pix_fmt,
                        crf=crf,
                    )
            _check_same(layout, episode, first)
            instruction = schema.instruction_for(episode.metadata.get("task"))
            if instruction not in instructions:
                instructions.append(instruction)
            task_index = instructions.index(instruction)
            columns = _frame_columns(episode, first, episode_index, task_index, frames)
            table = _table(columns, features)
            if writer is None:
                data_file = root / schema.DATA_PATH.format(chunk_index=0, file_index=0)
                data_file.parent.mkdir(parents=True, exist_ok=True)
                writer = pq.ParquetWriter(data_file, table.schema)
            writer.write_table(table)
            episode_stats = {
                key: vector_stats(columns[key])
                for key, ft in features.items()
                if ft["dtype"] != "video"
            }
            for key in episode_stats:
                numeric.setdefault(key, []).append(columns[key])
            row: dict[str, object] = {
                "episode_index": episode_index,
                "tasks": [instruction],
                "length": episode.num_steps,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": frames,
                "dataset_to_index": frames + episode.num_steps,
            }
            for camera, video in videos.items():
                key = schema.image_key(camera)
                images = episode.images[camera]
                start_s = video.frames / first.fps
                for image in images:
                    video.write(image)
                histogram = ImageHistogram()
                histogram.add(images)
                histograms.setdefault(key, ImageHistogram()).merge(histogram)
                episode_stats[key] = histogram.stats()
                row[f"videos/{key}/chunk_index"] = 0
                row[f"videos/{key}/file_index"] = 0
                row[f"videos/{key}/from_timestamp"] = start_s
                row[f"videos/{key}/to_timestamp"] = video.frames / first.fps
            row["meta/episodes/chunk_index"] = 0
            row["meta/episodes/file_index"] = 0
            row.update(flat_episode_columns(episode_stats))
            row[schema.EP_METADATA_JSON] = to_json(episode.metadata)
            row[schema.EP_SOURCE] = path.name
            controller, k_f = episode.metadata.get("controller"), episode.metadata.get("k_f")
            row["gelloforce/controller"] = None if controller is None else str(controller)
            row["gelloforce/k_f"] = float(k_f) if isinstance(k_f, int | float) else None
            row["gelloforce/success"] = episode.success
            rows.append(row)
            frames += episode.num_steps
    finally:
        if writer is not None:
            writer.close()
        for video in videos.values():
            video.close()
    assert first is not None
    for camera, video in videos.items():
        features[schema.image_key(camera)]["info"] = video.info()
    episodes_file = root / schema.EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes_file.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows), episodes_file)
    pq.write_table(_tasks_table(instructions), root / schema.TASKS_PATH)
    stats = {key: vector_stats(np.concatenate(parts)) for key, parts in numeric.items()}
    stats.update({key: h.stats() for key, h in histograms.items()})
    write_json(stats_to_json(stats), root / schema.STATS_PATH)
    info = {
        "codebase_version": schema.CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": len(rows),
        "total_frames": frames,
        "total_tasks": len(instructions),
        "chunks_size": schema.CHUNK_SIZE,
        "data_files_size_in_mb": schema.DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": schema.VIDEO_FILES_SIZE_IN_MB,
        "fps": first.fps,
        "splits": {"train": f"0:{len(rows)}"},
        "data_path": schema.DATA_PATH,
        "video_path": schema.VIDEO_PATH if videos else None,
        "features": features,
    }
    write_json(info, root / schema.INFO_PATH)
    write_json(
        {
            "exported_by": f"gelloforce {software_version()}",
            "source_files": [p.name for p in paths],
            "fields": {
                schema.STATE: "follower joints (rad) + gripper",
                schema.ACTION: "leader joint targets (rad) + gripper",
                schema.EFFORT: "follower tau_ext (Nm), arm joints",
                **{key: f"Episode.{attr}" for key, attr in schema.EXTRA_FEATURES.items()},
                schema.TIMESTAMP_S: "recorded time since the episode started (s)",
            },
            "episode_columns": {
                schema.EP_METADATA_JSON: "the episode's gelloforce metadata (JSON)",
                schema.EP_SOURCE: "the episode file it came from",
            },
        },
        root / schema.GELLOFORCE_PATH,
    )
    return len(rows), frames, first.fps, tuple(first.cameras), tuple(instructions)
