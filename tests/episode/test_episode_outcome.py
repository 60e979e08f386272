"""episode/outcome.py: a person's verdict replaces the recorder's, crash-safely."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from gelloforce.episode import IncompleteEpisodeError, load_episode
from gelloforce.episode.outcome import set_outcome
from gelloforce.episode.synthetic import write_synthetic_episode


def test_outcome_is_written_and_data_untouched(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=12, success=False)
    before = load_episode(path)
    meta = set_outcome(path, True, {"outcome_notes": "placed the nut"})
    after = load_episode(path)
    assert after.success is True and meta["success"] is True
    assert after.metadata["success_recorded"] is False
    assert after.metadata["success_labelled"] is True
    assert after.metadata["outcome_notes"] == "placed the nut"
    np.testing.assert_array_equal(after.qpos, before.qpos)
    np.testing.assert_array_equal(after.images["top"], before.images["top"])
    with h5py.File(path) as f:
        assert bool(f.attrs["success"]) is True
    # Relabelling again keeps the recorder's original verdict.
    set_outcome(path, False)
    assert load_episode(path).metadata["success_recorded"] is False
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_partial_file_is_refused_and_left_alone(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=5)
    with h5py.File(path, "r+") as f:
        f.attrs["complete"] = False
    with pytest.raises(IncompleteEpisodeError):
        set_outcome(path, True)
    with pytest.raises(ValueError, match="True or False"):
        set_outcome(path, "yes")  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
