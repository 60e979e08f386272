"""Tests for episode/writer.py: layout, dtypes, crash safety, discard."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from gelloforce.episode import (
    EpisodeStep,
    EpisodeWriter,
    IncompleteEpisodeError,
    dataset_info,
    list_episodes,
    list_partial_episodes,
    load_episode,
)
from gelloforce.episode.checksum import ATTR_CHECKSUMS, METADATA_KEY

CAMERAS = {"wrist": (12, 16), "scene": (10, 14)}
DOF = 8


def make_step(i: int, *, true_tau: bool = False) -> EpisodeStep:
    q = np.linspace(0, 1, DOF) + 0.01 * i
    return EpisodeStep(
        qpos=q,
        qvel=np.full(DOF, 0.5),
        tau_ext_nm=np.arange(DOF - 1, dtype=float) + i,
        action=q + 0.02,
        follower_qpos=q - 0.01,
        follower_qvel=np.full(DOF, 0.4),
        leader_present_current_ma=np.full(DOF, 9.0 * i),
        leader_goal_current_ma=np.full(DOF, 10.0 * i),
        leader_torque_nm=np.full(DOF, -0.1 * i),
        timestamp_s=0.02 * i,
        images={c: np.full((h, w, 3), i % 256, np.uint8) for c, (h, w) in CAMERAS.items()},
        tau_ext_true_nm=np.ones(DOF - 1) if true_tau else None,
    )


METADATA = {"task": "nut_assembly", "controller": "fp", "k_f": 0.4, "rate_hz": 50.0, "seed": 3}


def test_layout_dtypes_and_shapes(tmp_path: Path) -> None:
    with EpisodeWriter(tmp_path, 0, CAMERAS, DOF, METADATA, growth_rows=4) as writer:
        for i in range(10):  # more than growth_rows: the datasets must grow and be trimmed
            writer.append(make_step(i, true_tau=True))
        path = writer.finish(True, {"operator": "p01"})
    assert path == tmp_path / "episode_0.hdf5"
    with h5py.File(path, "r") as f:
        for name in ("/observations/qpos", "/observations/qvel", "/observations/effort", "/action"):
            assert f[name].shape == (10, DOF)
            assert f[name].dtype == np.float32
        assert f["/observations/images/wrist"].shape == (10, 12, 16, 3)
        assert f["/observations/images/scene"].dtype == np.uint8
        assert f["/timestamp_s"].dtype == np.float64
        assert f["/follower/tau_ext_true_nm"].shape == (10, DOF)
        assert bool(f.attrs["complete"]) is True
        assert bool(f.attrs["sim"]) is False  # ACT's loader reads root.attrs['sim']
        assert f.attrs["controller"] == "fp"
    episode = load_episode(path)
    assert episode.num_steps == 10
    np.testing.assert_allclose(episode.qpos[3], make_step(3).qpos, rtol=1e-6)
    # tau_ext is padded with a zero gripper column to the ACT width.
    np.testing.assert_allclose(episode.effort[5], np.r_[np.arange(7) + 5.0, 0.0])
    np.testing.assert_array_equal(episode.images["scene"][7], make_step(7).images["scene"])
    assert episode.success
    assert episode.metadata["k_f"] == 0.4
    assert episode.metadata["operator"] == "p01"
    assert episode.metadata["num_steps"] == 10
    assert episode.metadata["duration_s"] == pytest.approx(0.18)
    assert episode.metadata["software_version"]
    assert episode.effort_dof == 7


def test_keyword_append_matches_step(tmp_path: Path) -> None:
    with EpisodeWriter(tmp_path, "named-run", CAMERAS, DOF, METADATA) as writer:
        step = make_step(1)
        writer.append(**{f: getattr(step, f) for f in step.__slots__})
        path = writer.finish(False)
    assert path.name == "named-run.hdf5"
    assert not load_episode(path).success


def test_discard_leaves_nothing(tmp_path: Path) -> None:
    writer = EpisodeWriter(tmp_path, 1, CAMERAS, DOF, METADATA)
    writer.append(make_step(0))
    assert writer.partial_path.exists()
    writer.discard()
    writer.discard()  # idempotent
    assert list(tmp_path.iterdir()) == []


def test_exception_in_context_discards(tmp_path: Path) -> None:
    with (
        pytest.raises(RuntimeError, match="operator let go"),
        EpisodeWriter(tmp_path, 2, CAMERAS, DOF, METADATA) as writer,
    ):
        writer.append(make_step(0))
        raise RuntimeError("operator let go")
    assert list(tmp_path.iterdir()) == []


def test_bad_input_is_rejected_and_loses_nothing(tmp_path: Path) -> None:
    with EpisodeWriter(tmp_path, 3, CAMERAS, DOF, METADATA) as writer:
        writer.append(make_step(0))
        bad_shape = make_step(1)
        with pytest.raises(ValueError, match="qpos"):
            writer.append(EpisodeStep(**{**_fields(bad_shape), "qpos": np.zeros(7)}))
        with pytest.raises(ValueError, match="NaN"):
            writer.append(EpisodeStep(**{**_fields(bad_shape), "action": np.full(DOF, np.nan)}))
        with pytest.raises(ValueError, match="uint8"):
            images = {c: np.zeros((h, w, 3), np.float32) for c, (h, w) in CAMERAS.items()}
            writer.append(EpisodeStep(**{**_fields(bad_shape), "images": images}))
        with pytest.raises(ValueError, match="cameras"):
            writer.append(EpisodeStep(**{**_fields(bad_shape), "images": {}}))
        with pytest.raises(ValueError, match="non-decreasing"):
            writer.append(EpisodeStep(**{**_fields(bad_shape), "timestamp_s": -1.0}))
        with pytest.raises(ValueError, match="every step or in none"):
            writer.append(make_step(1, true_tau=True))
        writer.append(make_step(1))
        path = writer.finish(True)
    assert load_episode(path).num_steps == 2


def _fields(step: EpisodeStep) -> dict:
    return {f: getattr(step, f) for f in step.__slots__}


def test_refuses_to_overwrite_and_to_finish_empty(tmp_path: Path) -> None:
    with EpisodeWriter(tmp_path, 0, CAMERAS, DOF, METADATA) as writer:
        with pytest.raises(ValueError, match="no steps"):
            writer.finish(True)
        writer.append(make_step(0))
        writer.finish(True)
    with pytest.raises(FileExistsError):
        EpisodeWriter(tmp_path, 0, CAMERAS, DOF, METADATA)
    with pytest.raises(ValueError, match="set by the writer"):
        EpisodeWriter(tmp_path, 5, CAMERAS, DOF, {"success": True})
    with pytest.raises(TypeError, match="JSON"):
        EpisodeWriter(tmp_path, 6, CAMERAS, DOF, {"calibration": object()})
    with pytest.raises(ValueError, match="invalid episode name"):
        EpisodeWriter(tmp_path, "../escape", CAMERAS, DOF, METADATA)
    assert [p.name for p in tmp_path.iterdir()] == ["episode_0.hdf5"]


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, numpy as np
    from gelloforce.episode import EpisodeWriter, EpisodeStep
    writer = EpisodeWriter(sys.argv[1], 0, {"cam": (8, 8)}, 8, {"task": "t"}, growth_rows=2)
    i = 0
    while True:
        writer.append(EpisodeStep(
            qpos=np.zeros(8), qvel=np.zeros(8), tau_ext_nm=np.zeros(7), action=np.zeros(8),
            follower_qpos=np.zeros(8), follower_qvel=np.zeros(8),
            leader_present_current_ma=np.zeros(8), leader_goal_current_ma=np.zeros(8),
            leader_torque_nm=np.zeros(8),
            timestamp_s=0.02 * i, images={"cam": np.zeros((8, 8, 3), np.uint8)}))
        i += 1
        if i == 20:
            print("ready", flush=True)
    """
)


def test_sigkill_leaves_only_a_partial_file_the_reader_refuses(tmp_path: Path) -> None:
    env = dict(os.environ)  # the interpreter has gelloforce installed
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(tmp_path)],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert [p.name for p in tmp_path.iterdir()] == ["episode_0.hdf5.partial"]
    assert list_episodes(tmp_path) == []
    assert list_partial_episodes(tmp_path) == [tmp_path / "episode_0.hdf5.partial"]
    with pytest.raises((IncompleteEpisodeError, OSError)):
        load_episode(tmp_path / "episode_0.hdf5.partial")
    info = dataset_info(tmp_path)
    assert info.num_episodes == 0
    assert info.partial_files == ["episode_0.hdf5.partial"]
    # A partial renamed by hand still lacks the marker and is still refused.
    renamed = tmp_path / "episode_0.hdf5"
    (tmp_path / "episode_0.hdf5.partial").rename(renamed)
    assert list_episodes(tmp_path) == []
    with pytest.raises((IncompleteEpisodeError, OSError)):
        load_episode(renamed)
    assert dataset_info(tmp_path).invalid_files == ["episode_0.hdf5"]


@pytest.mark.parametrize("block_rows", [1, 7, 64])
def test_rows_written_in_blocks_give_the_row_by_rows_file(tmp_path: Path, block_rows: int) -> None:
    """Rows held in memory and written as slabs (episode/writer.py ``_write_pending``):
    the same datasets and the same digests as one row at a time, for a block that
    divides neither the checkpoint (50) nor the growth (4), and one larger than both."""
    files = {}
    for rows in sorted({1, block_rows}):
        out = tmp_path / f"block{rows}"
        with EpisodeWriter(
            out, 0, CAMERAS, DOF, METADATA, growth_rows=4, block_rows=rows
        ) as writer:
            for i in range(123):
                writer.append(make_step(i, true_tau=True))
                assert writer.num_steps == i + 1
            files[rows] = writer.finish(True)
    with h5py.File(files[1], "r") as one, h5py.File(files[block_rows], "r") as block:
        names: list[str] = []
        one.visit(lambda name: names.append(name) if isinstance(one[name], h5py.Dataset) else None)
        assert "observations/images/wrist" in names
        for name in names:
            np.testing.assert_array_equal(block[name][()], one[name][()], err_msg=name)
        digests = [json.loads(f.attrs[ATTR_CHECKSUMS]) for f in (one, block)]
    # Every dataset's digest is the same; the metadata's holds each file's creation time.
    for d in digests:
        d.pop(METADATA_KEY)
    assert digests[0] == digests[1] and "observations/images/wrist" in str(digests[0])
    assert load_episode(files[block_rows]).num_steps == 123  # the reader verifies the digests
