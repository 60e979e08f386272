"""LeRobot v3.0 export and import (issue 16): round trip, LeRobot's own loader, bad input.

The LeRobot tests use lerobot 0.4.4 when it is installed (benchmarks/install_lerobot.sh)
and skip otherwise. Videos are decoded by LeRobot's own default backend, torchcodec (the
``lerobot-bench`` extra installs it; it loads the system's FFmpeg, which the README's test
command installs with apt): nothing of LeRobot's reading path is replaced here.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gelloforce.app.cli import main
from gelloforce.episode.reader import list_episodes, load_episode
from gelloforce.episode.synthetic import write_synthetic_dataset
from gelloforce.learning.lerobot_format import (
    LeRobotFormatError,
    export_lerobot,
    import_lerobot,
    schema,
)

CAMERAS = ("top", "wrist")
STEPS = 20
HW = (24, 32)
FIELDS = (
    "qpos",
    "qvel",
    "effort",
    "action",
    "follower_qpos",
    "follower_qvel",
    "leader_present_current_ma",
    "leader_goal_current_ma",
    "leader_torque_nm",
    "timestamp_s",
    "tau_ext_true_nm",
    "env_state",
)
#: H.264 yuv420p at crf 18 on 24x32 images with sharp coloured squares: chroma is
#: subsampled, so edges differ; the mean error stays small.
MEAN_IMAGE_ERROR = 4.0


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("lerobot_src")
    write_synthetic_dataset(directory, 2, num_steps=STEPS, cameras=CAMERAS, image_hw=HW)
    return directory


@pytest.fixture(scope="module")
def exported(source, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lerobot_export") / "ds"
    export_lerobot(source, out)
    return out


def _image_error(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape and a.dtype == b.dtype == np.uint8
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


def test_round_trip_restores_episodes(source, exported, tmp_path):
    summary = import_lerobot(exported, tmp_path / "back")
    assert summary.episodes == 2 and summary.frames == 2 * STEPS
    assert summary.effort and summary.gelloforce_export
    originals, restored = list_episodes(source), list_episodes(tmp_path / "back")
    assert [p.name for p in originals] == [p.name for p in restored]
    for a_path, b_path in zip(originals, restored, strict=True):
        a, b = load_episode(a_path), load_episode(b_path)
        for name in FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), name
        assert set(a.images) == set(b.images) == set(CAMERAS)
        for camera in CAMERAS:
            assert _image_error(a.images[camera], b.images[camera]) < MEAN_IMAGE_ERROR
        imported = dict(b.metadata)
        assert imported.pop("lerobot_import")["format"] == "lerobot v3.0"
        assert imported == a.metadata  # controller, k_f, success, calibration, seed, ...


def test_lossless_video_option_restores_images_exactly(source, tmp_path):
    export_lerobot(source, tmp_path / "ds", pix_fmt="yuv444p", crf=0)
    import_lerobot(tmp_path / "ds", tmp_path / "back")
    for a_path, b_path in zip(list_episodes(source), list_episodes(tmp_path / "back"), strict=True):
        a, b = load_episode(a_path), load_episode(b_path)
        for camera in CAMERAS:
            assert np.array_equal(a.images[camera], b.images[camera])


def test_export_layout(exported):
    info = json.loads((exported / schema.INFO_PATH).read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 50
    assert info["total_episodes"] == 2 and info["total_frames"] == 2 * STEPS
    assert info["splits"] == {"train": "0:2"}
    features = info["features"]
    assert features["observation.state"]["shape"] == [8]
    assert features["observation.state"]["names"][-1] == "gripper"
    assert features["observation.effort"]["names"] == [f"joint_{i}" for i in range(1, 8)]
    video = features["observation.images.top"]
    assert video["dtype"] == "video" and video["shape"] == [*HW, 3]
    assert video["info"]["video.codec"] == "h264" and video["info"]["video.fps"] == 50
    stats = json.loads((exported / schema.STATS_PATH).read_text())
    for key in ("observation.state", "action", "observation.effort"):
        assert set(stats[key]) >= {"min", "max", "mean", "std", "count", "q01", "q50", "q99"}
        assert stats[key]["count"] == [2 * STEPS]
    assert np.asarray(stats["observation.images.top"]["mean"]).shape == (3, 1, 1)

    data = pq.read_table(exported / "data/chunk-000/file-000.parquet").to_pydict()
    assert data["index"] == list(range(2 * STEPS))
    assert data["frame_index"][:STEPS] == list(range(STEPS))
    np.testing.assert_allclose(data["timestamp"][:STEPS], np.arange(STEPS) / 50, atol=1e-6)
    episodes = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["dataset_from_index"] for e in episodes] == [0, STEPS]
    assert episodes[1]["videos/observation.images.top/from_timestamp"] == pytest.approx(0.4)
    assert json.loads(episodes[0][schema.EP_METADATA_JSON])["controller"] == "fp"
    assert episodes[0]["gelloforce/k_f"] == 0.5 and episodes[0]["gelloforce/success"] is True
    tasks = pq.read_table(exported / schema.TASKS_PATH).to_pydict()
    assert tasks == {"task_index": [0], "task": ["synthetic"]}  # unknown task: its name

    # Frame n of each camera's video is shown at n / fps, over all episodes.
    with av.open(str(exported / "videos/observation.images.top/chunk-000/file-000.mp4")) as f:
        stream = f.streams.video[0]
        times = [float(frame.pts * stream.time_base) for frame in f.decode(stream)]
    np.testing.assert_allclose(times, np.arange(2 * STEPS) / 50, atol=1e-9)


def test_task_instructions():
    assert schema.instruction_for("nut_assembly") == "assemble the nut onto the peg"
    assert schema.instruction_for("door_opening") == "open the door"
    assert schema.instruction_for("my_task") == "my_task"
    assert schema.task_for("open the door") == "door_opening"
    assert schema.task_for("pick the cube") == "pick the cube"


def _strip_to_standard_features(root: Path, *, effort: bool) -> None:
    """Make an export look like any LeRobot dataset: no gelloforce.* columns or metadata
    (and no effort unless ``effort``), as a dataset from another recorder would be."""
    info = json.loads((root / schema.INFO_PATH).read_text())
    drop = [k for k in info["features"] if k.startswith("gelloforce.")]
    if not effort:
        drop.append(schema.EFFORT)
    for key in drop:
        del info["features"][key]
    (root / schema.INFO_PATH).write_text(json.dumps(info))
    data = root / "data/chunk-000/file-000.parquet"
    pq.write_table(pq.read_table(data).drop_columns(drop), data)
    episodes = root / "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(episodes)
    pq.write_table(
        table.drop_columns([c for c in table.column_names if c.startswith("gelloforce/")]),
        episodes,
    )


@pytest.mark.parametrize("effort", [True, False], ids=["with_effort", "position_only"])
def test_import_of_a_plain_lerobot_dataset_fills_what_it_lacks(source, exported, tmp_path, effort):
    from gelloforce.learning.act.config import ACTConfig
    from gelloforce.learning.dataset import ChunkDataset, compute_stats

    copy = tmp_path / "plain"
    shutil.copytree(exported, copy)
    _strip_to_standard_features(copy, effort=effort)
    summary = import_lerobot(copy, tmp_path / "episodes")
    assert summary.effort is effort and not summary.gelloforce_export
    paths = list_episodes(tmp_path / "episodes")
    assert [p.name for p in paths] == ["episode_0.hdf5", "episode_1.hdf5"]
    original, imported = load_episode(list_episodes(source)[1]), load_episode(paths[1])
    assert np.array_equal(imported.follower_qpos, original.follower_qpos)
    assert np.array_equal(imported.action, original.action)
    assert np.array_equal(imported.qpos, original.action)  # the leader's joints: its targets
    assert not imported.qvel.any() and imported.tau_ext_true_nm is None
    np.testing.assert_allclose(imported.timestamp_s, np.arange(STEPS) / 50, atol=1e-6)
    meta = imported.metadata
    assert meta["task"] == "synthetic" and meta["rate_hz"] == 50.0 and meta["success"]
    assert "qvel" in meta["lerobot_import"]["filled"]
    if effort:
        assert np.array_equal(imported.effort, original.effort)
        assert "effort_recorded" not in meta
    else:
        assert not imported.effort.any() and meta["effort_recorded"] is False
    # What `gelloforce train` builds from the directory (no optimisation step here).
    config = ACTConfig(
        inputs="position+force" if effort else "position", camera_names=CAMERAS, chunk_size=5
    )
    chunks = ChunkDataset(paths, config, compute_stats(paths, config))
    batch = chunks.batch([0, STEPS + 3], device=__import__("torch").device("cpu"))
    assert batch["images"].shape == (2, 2, 3, *HW) and batch["actions"].shape == (2, 5, 8)


def test_state_and_action_of_different_widths_are_refused(exported, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(exported, copy)
    data = copy / "data/chunk-000/file-000.parquet"
    table = pq.read_table(data)
    state = np.asarray(table.column(schema.STATE).to_pylist(), dtype=np.float32)[:, :6]
    index = table.column_names.index(schema.STATE)
    table = table.set_column(index, schema.STATE, pa.array(state.tolist()))
    pq.write_table(table, data)
    with pytest.raises(LeRobotFormatError, match="must be .T, dof. of one width"):
        import_lerobot(copy, tmp_path / "out")


# --- LeRobot's own code ---------------------------------------------------------------


@pytest.fixture
def lerobot(monkeypatch, tmp_path):
    """LeRobot's dataset module, its parquet cache kept under the test's directory."""
    try:
        from lerobot.datasets import lerobot_dataset
    except Exception as exc:  # any import failure means "not installed here"
        pytest.skip(
            f"lerobot is not importable ({type(exc).__name__}: {exc}); install it "
            "with benchmarks/install_lerobot.sh"
        )
    import datasets.config

    # LeRobot reads parquet through `datasets`, which caches Arrow files: keep them here.
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", str(tmp_path / "hf_cache"))
    return lerobot_dataset


def test_lerobot_decodes_with_torchcodec(lerobot):
    """LeRobot's default backend is torchcodec, and it loads here (not a PyAV fallback)."""
    from lerobot.datasets.video_utils import get_safe_default_codec

    assert get_safe_default_codec() == "torchcodec"
    from torchcodec.decoders import VideoDecoder  # loads libtorchcodec and FFmpeg

    assert VideoDecoder is not None


def test_lerobot_loads_the_export(lerobot, source, exported):
    dataset = lerobot.LeRobotDataset(
        repo_id="local/test", root=exported, video_backend="torchcodec"
    )
    assert len(dataset) == 2 * STEPS and dataset.num_episodes == 2 and dataset.fps == 50
    assert dataset.meta.video_keys == [f"observation.images.{c}" for c in CAMERAS]
    episodes = [load_episode(p) for p in list_episodes(source)]
    for index in (0, STEPS - 1, STEPS, 2 * STEPS - 1):
        item = dataset[index]
        episode, t = episodes[index // STEPS], index % STEPS
        assert np.array_equal(item["observation.state"].numpy(), episode.follower_qpos[t])
        assert np.array_equal(item["action"].numpy(), episode.action[t])
        assert np.array_equal(item["observation.effort"].numpy(), episode.effort[t, :7])
        assert item["task"] == "synthetic"
        for camera in CAMERAS:
            image = item[f"observation.images.{camera}"]  # (3, H, W) float in [0, 1]
            ours = (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
            assert _image_error(ours, episode.images[camera][t]) < MEAN_IMAGE_ERROR
    assert set(dataset.meta.stats["observation.state"]) >= {"mean", "std", "q01", "q99"}


def _write_with_lerobot(lerobot, root: Path, *, effort: bool) -> None:
    """Two 20-frame episodes written by LeRobot's own writer (H.264 video)."""
    joints = schema.joint_names(8, gripper=True)
    features = {
        "observation.state": {"dtype": "float32", "shape": (8,), "names": joints},
        "action": {"dtype": "float32", "shape": (8,), "names": joints},
        "observation.images.front": {
            "dtype": "video",
            "shape": (*HW, 3),
            "names": ["height", "width", "channels"],
        },
    }
    if effort:
        features["observation.effort"] = {"dtype": "float32", "shape": (7,), "names": None}
    dataset = lerobot.LeRobotDataset.create(
        "local/written", fps=50, features=features, root=root, use_videos=True, vcodec="h264"
    )
    rng = np.random.default_rng(0)
    for _episode in range(2):
        for _t in range(STEPS):
            frame = {
                "observation.state": rng.normal(size=8).astype(np.float32),
                "action": rng.normal(size=8).astype(np.float32),
                "observation.images.front": rng.integers(0, 255, (*HW, 3), dtype=np.uint8),
                "task": "open the door",
            }
            if effort:
                frame["observation.effort"] = rng.normal(size=7).astype(np.float32)
            dataset.add_frame(frame)
        dataset.save_episode(parallel_encoding=False)
    dataset.finalize()


@pytest.mark.parametrize("effort", [True, False], ids=["with_effort", "position_only"])
def test_dataset_written_by_lerobot_imports_for_training(lerobot, tmp_path, effort):
    from gelloforce.learning.act.config import ACTConfig
    from gelloforce.learning.dataset import ChunkDataset, compute_stats

    _write_with_lerobot(lerobot, tmp_path / "written", effort=effort)
    summary = import_lerobot(tmp_path / "written", tmp_path / "episodes")
    assert summary.episodes == 2 and summary.effort is effort and not summary.gelloforce_export
    paths = list_episodes(tmp_path / "episodes")
    episode = load_episode(paths[0])
    written = pq.read_table(tmp_path / "written/data/chunk-000/file-000.parquet").to_pydict()
    state = np.asarray(written["observation.state"][:STEPS], dtype=np.float32)
    assert np.array_equal(episode.follower_qpos, state)
    assert episode.images["front"].shape == (STEPS, *HW, 3)
    assert episode.metadata["task"] == "door_opening"
    assert episode.metadata.get("effort_recorded", True) is effort
    # What `gelloforce train` builds from the directory (no optimisation step here).
    config = ACTConfig(
        inputs="position+force" if effort else "position", camera_names=("front",), chunk_size=5
    )
    chunks = ChunkDataset(paths, config, compute_stats(paths, config))
    batch = chunks.batch([0, STEPS + 3], device=__import__("torch").device("cpu"))
    assert batch["images"].shape == (2, 1, 3, *HW) and batch["actions"].shape == (2, 5, 8)
    # And `gelloforce train` trains on it: 20 optimiser steps of the small preset.
    run = tmp_path / "run"
    inputs = "position+force" if effort else "position"
    train = ["train", "--data", str(tmp_path / "episodes"), "--inputs", inputs]
    train += ["--preset", "small", "--steps", "20", "--val-every", "10", "--device", "cpu"]
    assert main([*train, "--no-progress-bar", "--out", str(run)]) == 0
    events = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
    losses = [e["loss"] for e in events if e["event"] == "step" and e.get("loss") is not None]
    assert losses and np.all(np.isfinite(losses)) and events[-1]["event"] == "done"
    assert events[-1]["step"] == 20
    assert (run / "policy_last.pt").is_file()


# --- bad input and output ----------------------------------------------------------------


def _copy(exported: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(exported, copy)
    return copy


def test_corrupted_data_parquet_is_a_clear_error(exported, tmp_path, capsys):
    copy = _copy(exported, tmp_path)
    data = copy / "data/chunk-000/file-000.parquet"
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(LeRobotFormatError, match="file-000.parquet is not a readable parquet"):
        import_lerobot(copy, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["copy"]  # no temporary directory left
    rc = main(
        [
            "dataset",
            "import",
            "--format",
            "lerobot",
            "--data",
            str(copy),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert rc == 2
    assert "not a readable parquet file" in capsys.readouterr().err


def test_corrupted_episodes_table_and_missing_info(exported, tmp_path):
    copy = _copy(exported, tmp_path)
    (copy / "meta/episodes/chunk-000/file-000.parquet").write_bytes(b"PAR1 garbage")
    with pytest.raises(LeRobotFormatError, match="meta/episodes/chunk-000/file-000.parquet"):
        import_lerobot(copy, tmp_path / "out")
    (copy / schema.INFO_PATH).unlink()
    with pytest.raises(LeRobotFormatError, match="info.json is missing"):
        import_lerobot(copy, tmp_path / "out")


def test_missing_video_frames_are_a_clear_error(exported, tmp_path):
    copy = _copy(exported, tmp_path)
    video = copy / "videos/observation.images.wrist/chunk-000/file-000.mp4"
    video.write_bytes(b"not a video")
    with pytest.raises(LeRobotFormatError, match="observation.images.wrist.*cannot decode"):
        import_lerobot(copy, tmp_path / "out")


def test_cli_export_import_and_no_silent_overwrite(source, tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["dataset", "export", "--format", "lerobot", "--data", str(source), "--out", str(out)]
    assert main(args) == 0
    assert "exported 2 episodes (40 frames at 50 Hz" in capsys.readouterr().out
    marker = out / "meta/info.json"
    before = marker.stat().st_mtime_ns
    assert main(args) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert marker.stat().st_mtime_ns == before
    assert main([*args, "--overwrite"]) == 0
    back = tmp_path / "back"
    imp = ["dataset", "import", "--format", "lerobot", "--data", str(out), "--out", str(back)]
    assert main(imp) == 0
    assert len(list_episodes(back)) == 2
    assert main(imp) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["back", "ds"]


def test_output_never_replaces_the_input(source, exported):
    with pytest.raises(LeRobotFormatError, match="is or contains the input"):
        export_lerobot(source, source, overwrite=True)
    with pytest.raises(LeRobotFormatError, match="is or contains the input"):
        import_lerobot(exported, exported.parent, overwrite=True)
    assert len(list_episodes(source)) == 2 and (exported / schema.INFO_PATH).is_file()


def test_export_of_an_empty_directory_fails_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    rc = main(
        [
            "dataset",
            "export",
            "--format",
            "lerobot",
            "--data",
            str(tmp_path / "empty"),
            "--out",
            str(tmp_path / "ds"),
        ]
    )
    assert rc == 2 and "no finished episode" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]
