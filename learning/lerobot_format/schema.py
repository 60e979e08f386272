"""The LeRobotDataset v3.0 layout as gelloforce writes and reads it.

Learned from the format's published description and LeRobot 0.4.4's dataset code (read,
not copied; LeRobot is never imported here). A v3.0 dataset is a directory::

    meta/info.json                         fps, features (dtype, shape, names), totals
    meta/stats.json                        per feature: min, max, mean, std, count, q01..q99
    meta/tasks.parquet                     index: the task's language instruction; task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode (lengths, file offsets)
    data/chunk-000/file-000.parquet        one row per frame
    videos/<key>/chunk-000/file-000.mp4    one video per camera, the episodes one after another

What LeRobot's own tools and policies read (``observation.*``, ``action``) is the
standard part; everything only gelloforce needs to restore its episodes exactly lives
under the ``gelloforce.`` prefix (data columns) and ``gelloforce/`` (episode columns), which
LeRobot's policies ignore: keys starting with ``observation`` are policy inputs there, so the
leader's joints (which give the action away) must not be one of them.
"""

from __future__ import annotations

CODEBASE_VERSION = "v3.0"
CHUNK_SIZE = 1000  # LeRobot's default number of files per chunk folder
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200

INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
GELLOFORCE_PATH = "meta/gelloforce.json"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"

# Standard features.
STATE = "observation.state"  # follower joints + gripper
ACTION = "action"  # leader joint targets
EFFORT = "observation.effort"  # follower tau_ext (Nm), arm joints only
IMAGE_PREFIX = "observation.images."

# Columns every frame has (LeRobot's DEFAULT_FEATURES).
INDEX_FEATURES: dict[str, str] = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}

# gelloforce's own per-frame fields: data column -> Episode attribute.
EXTRA_FEATURES: dict[str, str] = {
    "gelloforce.leader_qpos": "qpos",
    "gelloforce.leader_qvel": "qvel",
    "gelloforce.follower_qvel": "follower_qvel",
    "gelloforce.leader_present_current_ma": "leader_present_current_ma",
    "gelloforce.leader_goal_current_ma": "leader_goal_current_ma",
    "gelloforce.leader_torque_nm": "leader_torque_nm",
    "gelloforce.tau_ext_true_nm": "tau_ext_true_nm",
    "gelloforce.env_state": "env_state",
}
#: Exports of episode format 2 and earlier: the one (present) leader current.
LEGACY_LEADER_CURRENT = "gelloforce.leader_current_ma"
#: The recorded timestamps (float64); ``timestamp`` is frame_index / fps as LeRobot needs.
TIMESTAMP_S = "gelloforce.timestamp_s"

# Episode-row columns gelloforce adds.
EP_METADATA_JSON = "gelloforce/metadata_json"
EP_SOURCE = "gelloforce/source_file"
#: Also plain columns, for a quick look: gelloforce/controller, gelloforce/k_f, gelloforce/success.

#: The instruction LeRobot stores as each task's text; other tasks use their name.
TASK_INSTRUCTIONS: dict[str, str] = {
    "nut_assembly": "assemble the nut onto the peg",
    "door_opening": "open the door",
    "drawer_opening": "open the drawer",
    "whiteboard_erasing": "erase the whiteboard",
}

# Video encoding defaults (H.264; see learning/lerobot_format/video.py).
PIX_FMTS = ("yuv420p", "yuv444p")
DEFAULT_PIX_FMT = "yuv420p"
DEFAULT_CRF = 18

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(round(q * 100)):02d}" for q in QUANTILES)


def instruction_for(task: str | None) -> str:
    """The language instruction of a gelloforce task name (the name itself if unknown)."""
    if not task:
        return "unknown task"
    return TASK_INSTRUCTIONS.get(task, task)


def task_for(instruction: str) -> str:
    """The gelloforce task name of an instruction (the instruction itself if unknown)."""
    for name, text in TASK_INSTRUCTIONS.items():
        if text == instruction:
            return name
    return instruction


def joint_names(width: int, *, gripper: bool) -> list[str]:
    """``joint_1 .. joint_n`` (+ ``gripper`` as the last column when ``gripper``)."""
    arm = width - 1 if gripper else width
    names = [f"joint_{i + 1}" for i in range(arm)]
    return [*names, "gripper"] if gripper else names


def image_key(camera: str) -> str:
    return IMAGE_PREFIX + camera
