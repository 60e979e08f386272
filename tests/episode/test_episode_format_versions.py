"""Files of earlier format versions stay readable (episode/layout.py FORMAT_VERSION)."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np

from gelloforce.episode import layout, list_episodes, load_episode

#: Written by the format-2 writer (before the leader's present and goal currents were
#: recorded apart): ``write_synthetic_episode(dir, 0, num_steps=6, cameras=("wrist",),
#: image_hw=(8, 8))`` at commit 7ca9db3.
FORMAT2 = Path(__file__).parent / "data" / "format2_episode_0.hdf5"


def test_a_format_2_episode_reads_with_its_one_current_as_the_present_current(
    tmp_path: Path,
) -> None:
    data = tmp_path / "old"
    data.mkdir()
    shutil.copy(FORMAT2, data / "episode_0.hdf5")
    with h5py.File(data / "episode_0.hdf5", "r") as file:
        assert int(file.attrs[layout.ATTR_FORMAT_VERSION]) == 2
        assert layout.LEGACY_LEADER_CURRENT in file and layout.LEADER_GOAL_CURRENT not in file
        legacy = np.asarray(file[layout.LEGACY_LEADER_CURRENT][()])
    assert [p.name for p in list_episodes(data)] == ["episode_0.hdf5"]
    episode = load_episode(data / "episode_0.hdf5")  # checksums verified as format 2 wrote them
    assert episode.num_steps == 6 and episode.images["wrist"].shape == (6, 8, 8, 3)
    assert np.array_equal(episode.leader_present_current_ma, legacy)
    assert episode.leader_goal_current_ma is None  # not recorded before format 3


def test_new_episodes_record_both_currents(tmp_path: Path) -> None:
    from gelloforce.episode.synthetic import write_synthetic_episode

    path = write_synthetic_episode(tmp_path, 0, num_steps=5, image_hw=(8, 8))
    with h5py.File(path, "r") as file:
        assert int(file.attrs[layout.ATTR_FORMAT_VERSION]) == layout.FORMAT_VERSION == 3
        assert layout.LEGACY_LEADER_CURRENT not in file
    episode = load_episode(path)
    assert episode.leader_goal_current_ma is not None
    assert episode.leader_goal_current_ma.shape == episode.leader_present_current_ma.shape
