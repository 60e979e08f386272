"""Issue 12, F6: damaged episodes are refused by every reader with one line naming file and dataset."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from gelloforce.app.cli import main
from gelloforce.episode import (
    DamagedEpisodeError,
    IncompleteEpisodeError,
    dataset_info,
    load_episode,
    verify_episode,
)
from gelloforce.episode.checksum import ATTR_CHECKSUMS
from gelloforce.episode.synthetic import write_synthetic_episode

IMAGES = "/observations/images/top"


def _xor_image_bytes(path: Path, frame: int = 3, nbytes: int = 4096) -> None:
    with h5py.File(path, "r") as file:
        info = file[IMAGES].id.get_chunk_info(frame)
    assert info.size >= nbytes
    with open(path, "r+b") as raw:
        raw.seek(info.byte_offset)
        data = bytearray(raw.read(nbytes))
        raw.seek(info.byte_offset)
        raw.write(bytes(b ^ 0x5A for b in data))


def _one_line(message: str, path: Path) -> None:
    assert "\n" not in message and str(path) in message


def test_f6_xored_image_data_is_refused_by_load_info_verify_and_replay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=20)
    assert verify_episode(path) is True
    _xor_image_bytes(path)
    for load_images in (True, False):  # the training set loads without images, reads them later
        with pytest.raises(DamagedEpisodeError) as caught:
            load_episode(path, load_images=load_images)
        _one_line(str(caught.value), path)
        assert IMAGES in str(caught.value)
    info = dataset_info(tmp_path, verify=True)
    assert info.num_episodes == 0 and IMAGES in info.damaged_files["episode_0.hdf5"]
    capsys.readouterr()
    assert main(["dataset", "info", "--verify", str(tmp_path)]) == 1
    assert f"DAMAGED: {path}: dataset {IMAGES} is damaged" in capsys.readouterr().out
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert IMAGES in err and len(err.splitlines()) == 1


def test_f6_train_refuses_a_damaged_dataset_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    for i in range(2):
        write_synthetic_episode(data, i, num_steps=20, seed=i)
    _xor_image_bytes(data / "episode_1.hdf5")
    code = main(
        ["train", "--data", str(data), "--preset", "small", "--steps", "1"]
        + ["--out", str(tmp_path / "run"), "--no-progress-bar"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert "episode_1.hdf5" in err[-1] and IMAGES in err[-1]


def test_f6_random_bit_flips_never_pass_as_valid_nor_give_a_traceback(tmp_path: Path) -> None:
    original = write_synthetic_episode(tmp_path / "orig", 0, num_steps=20, image_hw=(16, 16))
    reference = load_episode(original)
    size = original.stat().st_size
    rng = np.random.default_rng(12)
    outcomes = {"refused": 0, "unchanged": 0}
    for trial in range(60):
        path = tmp_path / f"flip_{trial}" / "episode_0.hdf5"
        path.parent.mkdir()
        shutil.copyfile(original, path)
        data = bytearray(path.read_bytes())
        for offset in rng.integers(0, size, size=int(rng.integers(1, 40))):
            data[offset] ^= 1 << int(rng.integers(0, 8))
        path.write_bytes(bytes(data))
        try:
            episode = load_episode(path)
        except IncompleteEpisodeError as exc:  # DamagedEpisodeError included
            _one_line(str(exc), path)
            outcomes["refused"] += 1
            continue
        # Accepted only if the flips hit bytes that hold nothing (HDF5 free space).
        assert episode.metadata == reference.metadata
        for name in ("qpos", "action", "effort", "timestamp_s"):
            np.testing.assert_array_equal(getattr(episode, name), getattr(reference, name))
        np.testing.assert_array_equal(episode.images["top"], reference.images["top"])
        outcomes["unchanged"] += 1
    assert outcomes["refused"] >= 40, outcomes


def test_f6_episodes_without_checksums_still_read(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=5, image_hw=(8, 8))
    with h5py.File(path, "r+") as file:
        del file.attrs[ATTR_CHECKSUMS]  # as every episode written before issue 12
        file.attrs["format_version"] = 1
    assert load_episode(path).num_steps == 5
    assert verify_episode(path) is False
    info = dataset_info(tmp_path, verify=True)
    assert info.num_episodes == 1 and info.verified == [] and not info.damaged_files


def test_f6_a_format_2_episode_without_checksums_is_refused(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=5, image_hw=(8, 8))
    with h5py.File(path, "r+") as file:
        del file.attrs[ATTR_CHECKSUMS]
    with pytest.raises(DamagedEpisodeError, match="checksums missing"):
        load_episode(path)


def test_f6_metadata_tampering_is_refused_and_a_relabel_is_not(tmp_path: Path) -> None:
    from gelloforce.episode.outcome import set_outcome

    path = write_synthetic_episode(tmp_path, 0, num_steps=5, image_hw=(8, 8))
    set_outcome(path, False, {"notes": "dropped the nut"})
    assert load_episode(path).metadata["success"] is False
    assert verify_episode(path)
    with h5py.File(path, "r+") as file:
        text = file.attrs["metadata_json"]
        file.attrs["metadata_json"] = text.replace('"k_f": 0.5', '"k_f": 0.05')
    with pytest.raises(DamagedEpisodeError, match="metadata"):
        load_episode(path)


def test_f6_info_without_verify_catches_tampered_metadata(tmp_path: Path) -> None:
    path = write_synthetic_episode(tmp_path, 0, num_steps=5, image_hw=(8, 8))
    with h5py.File(path, "r+") as file:
        file.attrs["metadata_json"] = file.attrs["metadata_json"].replace(
            '"success": true', '"success": false'
        )
    info = dataset_info(tmp_path)
    assert info.num_episodes == 0 and "metadata" in info.damaged_files["episode_0.hdf5"]


def test_a_dataset_claiming_2_40_rows_is_refused_at_once(tmp_path: Path) -> None:
    """A flipped bit in a dataspace (found by the bit-flip test above after the file
    layout changed): hashing 2**40 rows block by block never ended. The shapes are
    checked against the episode's rows before anything is read."""

    path = write_synthetic_episode(tmp_path, 0, num_steps=20, image_hw=(16, 16))
    with h5py.File(path, "r+") as file:
        file["/observations/qpos"].resize(2**40, axis=0)  # sparse: nothing is allocated
    with pytest.raises(IncompleteEpisodeError, match="rows where the episode has 20"):
        load_episode(path)
