"""A full disk under the episode writer ends the episode with an error (issue 28).

On a real tmpfs the test mounts. Before, each row looked its dataset up (``file[p][i]``)
and HDF5 wrote the chunk when that temporary dataset closed; h5py turned the failed
write into an "Exception ignored" on stderr, so ``append`` and ``checkpoint`` went on
as if the rows were stored (700 rows "written" with 0 bytes free), and the process
crashed (SIGSEGV) when the file was closed at exit. Now the writer stops while the file
is whole and a reserve is free.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from gelloforce.episode import (
    EpisodeStep,
    EpisodeWriter,
    list_partial_episodes,
    load_episode,
    verify_episode,
)
from gelloforce.episode.disk_space import is_disk_full
from gelloforce.episode.salvage import salvage_folder
from gelloforce.episode.writer import MIN_FREE_BYTES
from tests.app.small_disk import fill_disk, mounted_tmpfs

CAMERAS = {"wrist": (48, 64), "scene": (48, 64)}


def _step(i: int, rng: np.random.Generator) -> EpisodeStep:
    z = np.zeros(8)
    frames = {c: rng.integers(0, 255, (h, w, 3), dtype=np.uint8) for c, (h, w) in CAMERAS.items()}
    return EpisodeStep(
        qpos=z, qvel=z, tau_ext_nm=np.zeros(7), action=z, follower_qpos=z, follower_qvel=z,
        leader_present_current_ma=z, leader_goal_current_ma=z, leader_torque_nm=z,
        timestamp_s=0.02 * i, images=frames,
    )  # fmt: skip


def _leave_free(folder: Path, left: int) -> Path:
    filler = fill_disk(folder)
    os.truncate(filler, max(0, filler.stat().st_size - left))
    return filler


@pytest.mark.parametrize("reserve", [0, 6 * 2**20])
def test_the_writer_stops_before_the_disk_is_full(tmp_path: Path, reserve: int) -> None:
    """A row that could meet the full disk is refused with a disk-full ``OSError``, raised
    by the writer's own check (HDF5 never sees ENOSPC, which it does not survive); the
    episode is discarded cleanly, and once space is back the next one is whole."""
    kept = max(reserve, MIN_FREE_BYTES)
    with mounted_tmpfs(tmp_path / "small", "16m") as mount:
        filler = _leave_free(mount, kept + 256 * 1024)
        rng = np.random.default_rng(0)
        writer = EpisodeWriter(mount / "ep", 0, CAMERAS, 8, {}, reserve_bytes=reserve)
        with pytest.raises(OSError) as raised:
            for i in range(2000):  # 36 MiB of frames, far beyond what is free
                writer.append(_step(i, rng))
        assert is_disk_full(raised.value) and "MiB are kept free" in str(raised.value)
        assert 0 < i < 50  # at the 256 KiB beyond the reserve, not at the end
        writer.discard()
        assert list_partial_episodes(mount / "ep") == [] and not list((mount / "ep").iterdir())

        filler.unlink()
        with EpisodeWriter(mount / "ep", 1, CAMERAS, 8, {}) as again:
            for i in range(60):
                again.append(_step(i, rng))
            path = again.finish(True)
        assert verify_episode(path) and load_episode(path).num_steps == 60


def test_a_refused_row_leaves_a_whole_file_that_keep_hands_to_salvage(tmp_path: Path) -> None:
    """What the recorder does on a full disk: after the refusal, ``keep`` flushes the rows
    held in memory (they fit above the reserve: that is what the refusal keeps free),
    closes the file and leaves it as ``.partial``; salvage makes every row an episode."""
    with mounted_tmpfs(tmp_path / "small", "16m") as mount:
        filler = _leave_free(mount, MIN_FREE_BYTES + 256 * 1024)
        rng = np.random.default_rng(0)
        writer = EpisodeWriter(mount / "ep", 0, CAMERAS, 8, {"task": "t"})
        with pytest.raises(OSError) as raised:
            for i in range(2000):
                writer.append(_step(i, rng))
        assert is_disk_full(raised.value) and 0 < i < 50  # none flushed by a checkpoint yet
        assert writer.keep("the disk filled") == i == writer.num_steps
        assert writer.state == "kept"
        writer.discard()  # nothing to do: kept for salvage
        assert [p.name for p in list_partial_episodes(mount / "ep")] == ["episode_0.hdf5.partial"]

        filler.unlink()
        [result] = salvage_folder(mount / "ep")
        assert result.episode is not None and result.steps == i, result
        assert result.reason == "the disk filled"
        assert verify_episode(result.episode)
        episode = load_episode(result.episode)
        assert episode.num_steps == i and episode.metadata["interrupted"]
        assert episode.metadata["interrupted_reason"].startswith("the disk filled; ")
