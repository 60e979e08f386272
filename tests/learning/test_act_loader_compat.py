"""ACT's own loader reads a dataset as `gelloforce record` writes it.

The reads below are the ones the original ACT code makes (``utils.py`` of
tonyzhaozh/act: ``get_norm_stats`` and ``EpisodicDataset.__getitem__``), in the same
order, with the same paths, attributes, shapes and dtype conversions, written out here
so that the test needs neither that repository nor its CUDA-only training script. A
renamed file, a missing attribute or a dataset of the wrong rank fails here exactly
where ACT would fail.

One thing ACT cannot do is not tested: ``get_norm_stats`` stacks whole episodes, so it
needs every episode to have the same length (a known ACT limitation; our demonstrations
end when the task is done). The statistics are computed here over the concatenated
steps instead, which is what that stack-then-mean computes for equal lengths.
"""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
import torch

from gelloforce.app.cli import main

CAMERAS = ("wrist", "scene")
NUM_EPISODES = 2


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> str:
    out = tmp_path_factory.mktemp("act_layout") / "nut"
    code = main(
        [
            "record",
            "--task",
            "nut_assembly",
            "--episodes",
            str(NUM_EPISODES),
            "--operator",
            "scripted",
            "--cameras",
            "wrist:24x32,scene:24x32",
            "--workers",
            "1",
            "--no-progress-bar",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return str(out)


def _act_norm_stats(dataset_dir: str, num_episodes: int) -> dict[str, torch.Tensor]:
    """ACT's ``get_norm_stats``: per-episode reads, then mean/std over all steps."""
    qpos_all, action_all = [], []
    for episode_idx in range(num_episodes):
        dataset_path = os.path.join(dataset_dir, f"episode_{episode_idx}.hdf5")
        with h5py.File(dataset_path, "r") as root:
            qpos = root["/observations/qpos"][()]
            _qvel = root["/observations/qvel"][()]
            action = root["/action"][()]
        qpos_all.append(torch.from_numpy(qpos))
        action_all.append(torch.from_numpy(action))
    qpos_t, action_t = torch.cat(qpos_all), torch.cat(action_all)
    return {
        "action_mean": action_t.mean(dim=0),
        "action_std": torch.clip(action_t.std(dim=0), 1e-2, 10),
        "qpos_mean": qpos_t.mean(dim=0),
        "qpos_std": torch.clip(qpos_t.std(dim=0), 1e-2, 10),
    }


def _act_getitem(dataset_dir: str, episode_id: int, start_ts: int, stats: dict) -> tuple:
    """ACT's ``EpisodicDataset.__getitem__`` for one (episode, start step)."""
    dataset_path = os.path.join(dataset_dir, f"episode_{episode_id}.hdf5")
    with h5py.File(dataset_path, "r") as root:
        is_sim = root.attrs["sim"]
        original_action_shape = root["/action"].shape
        episode_len = original_action_shape[0]
        qpos = root["/observations/qpos"][start_ts]
        _qvel = root["/observations/qvel"][start_ts]
        image_dict = {cam: root[f"/observations/images/{cam}"][start_ts] for cam in CAMERAS}
        if is_sim:
            action = root["/action"][start_ts:]
            action_len = episode_len - start_ts
        else:
            action = root["/action"][max(0, start_ts - 1) :]
            action_len = episode_len - max(0, start_ts - 1)
    padded_action = np.zeros(original_action_shape, dtype=np.float32)
    padded_action[:action_len] = action
    is_pad = np.zeros(episode_len)
    is_pad[action_len:] = 1
    all_cam_images = np.stack([image_dict[cam] for cam in CAMERAS], axis=0)
    image_data = torch.einsum("k h w c -> k c h w", torch.from_numpy(all_cam_images)) / 255.0
    action_data = (torch.from_numpy(padded_action).float() - stats["action_mean"]) / stats[
        "action_std"
    ]
    qpos_data = (torch.from_numpy(qpos).float() - stats["qpos_mean"]) / stats["qpos_std"]
    return bool(is_sim), image_data, qpos_data, action_data, torch.from_numpy(is_pad).bool()


def test_files_are_named_as_act_opens_them(recorded: str) -> None:
    names = sorted(os.listdir(recorded))
    assert [f"episode_{i}.hdf5" for i in range(NUM_EPISODES)] == [
        n for n in names if n.startswith("episode_")
    ]


def test_act_reads_every_field_it_needs_with_the_shapes_it_expects(recorded: str) -> None:
    stats = _act_norm_stats(recorded, NUM_EPISODES)
    assert stats["qpos_mean"].shape == stats["action_mean"].shape == (8,)  # 7 joints + gripper
    for episode_id in range(NUM_EPISODES):
        with h5py.File(os.path.join(recorded, f"episode_{episode_id}.hdf5"), "r") as root:
            length = root["/action"].shape[0]
            assert root["/observations/qpos"].dtype.kind == "f"
            assert root["/observations/images/wrist"].dtype == np.uint8
        assert length > 100  # a whole demonstration at 50 Hz
        for start_ts in (0, length // 2, length - 1):
            is_sim, images, qpos, action, is_pad = _act_getitem(
                recorded, episode_id, start_ts, stats
            )
            assert is_sim  # simulated: ACT takes the actions from start_ts on
            assert images.shape == (len(CAMERAS), 3, 24, 32) and images.dtype == torch.float32
            assert float(images.min()) >= 0.0 and float(images.max()) <= 1.0
            assert float(images.std()) > 0.0  # real pictures, not blank frames
            assert qpos.shape == (8,) and torch.isfinite(qpos).all()
            assert action.shape == (length, 8) and torch.isfinite(action).all()
            assert int((~is_pad).sum()) == length - start_ts


def test_act_sees_the_leader_as_action_and_state(recorded: str) -> None:
    """ACT's convention: qpos is the robot state the policy sees, action the next target;
    in a GELLO recording both are the leader's joints (action = the leader's command)."""
    with h5py.File(os.path.join(recorded, "episode_0.hdf5"), "r") as root:
        qpos = root["/observations/qpos"][()]
        action = root["/action"][()]
    assert qpos.shape == action.shape
    # The leader's command moves: a demonstration, not a robot standing still.
    assert np.ptp(action[:, :7], axis=0).max() > 0.3
