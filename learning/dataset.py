"""Training samples for ACT: (state, images, effort, env_state) at step t and a[t : t+k].

Why it is laid out this way: on a 2-core CPU the first data path (a Python loop per
sample, normalising and padding with NumPy, stacking, then converting) cost as much as
the small model's forward pass. Now every episode is decoded once, when the dataset is
built, into contiguous tensors: normalised float32 states, efforts and object states
(one row per sample), an action table in which each episode is followed by ``k`` padding
rows, and one uint8 image tensor. A batch is then a handful of tensor gathers with no
per-sample Python (``benchmarks/act_speed.py --data`` compares both paths in one run;
``batch_per_sample`` keeps the first path as the reference the equivalence test
compares against).

Images are held in memory when they fit ``max_preload_bytes``; otherwise they are read
frame by frame from the HDF5 files (one chunk per frame), so paper-sized datasets with
several cameras train with bounded memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np
import torch

from gelloforce.episode import layout
from gelloforce.episode.reader import Episode, load_episode
from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.augment import random_shift_frames


class ChunkDataset:
    """All (episode, t) pairs of some episodes, returned as normalised batches."""

    def __init__(
        self,
        episodes: Sequence[Path],
        config: ACTConfig,
        stats: NormStats,
        *,
        max_preload_bytes: int = 8 * 1024**3,
    ) -> None:
        if not episodes:
            raise ValueError("no episodes")
        self.config = config
        self.stats = stats
        self.paths = list(episodes)
        self.episodes: list[Episode] = [load_episode(p, load_images=False) for p in self.paths]
        self._check_compatible()
        lengths = np.array([e.num_steps for e in self.episodes], dtype=np.int64)
        self.index = np.array(
            [(e, t) for e, n in enumerate(lengths) for t in range(n)], dtype=np.int64
        )
        self._build_tables(lengths)
        self._images: torch.Tensor | None = None  # (N, cams, H, W, 3) uint8
        self._files: dict[int, h5py.File] = {}
        if config.camera_names:
            with h5py.File(self.paths[0], "r") as f:
                frame_bytes = sum(
                    int(np.prod(f[f"{layout.IMAGES_GROUP}/{c}"].shape[1:]))
                    for c in config.camera_names
                )
            if frame_bytes * int(lengths.sum()) <= max_preload_bytes:
                self._images = self._read_all_images(lengths)

    def __len__(self) -> int:
        return len(self.index)

    # --- construction ----------------------------------------------------------------

    def _check_compatible(self) -> None:
        cfg = self.config
        for episode in self.episodes:
            cams = set(episode.metadata.get("cameras", {}))
            missing = set(cfg.camera_names) - cams
            if missing:
                raise ValueError(f"{episode.path.name}: missing cameras {sorted(missing)}")
            state = episode_state(episode, cfg)
            if state.shape[1] != cfg.state_dim or episode.action.shape[1] != cfg.action_dim:
                raise ValueError(
                    f"{episode.path.name}: {cfg.state_source} state/action width "
                    f"{state.shape[1]}/"
                    f"{episode.action.shape[1]} != model {cfg.state_dim}/{cfg.action_dim}"
                )
            if episode.effort_dof < cfg.effort_dim:
                raise ValueError(
                    f"{episode.path.name}: {episode.effort_dof} torque columns < {cfg.effort_dim}"
                )
            if cfg.env_state_dim:
                width = 0 if episode.env_state is None else episode.env_state.shape[1]
                if width != cfg.env_state_dim:
                    raise ValueError(
                        f"{episode.path.name}: env_state width {width} != model "
                        f"{cfg.env_state_dim} (record with the task's env_state)"
                    )

    def _build_tables(self, lengths: np.ndarray) -> None:
        cfg, stats, k = self.config, self.stats, self.config.chunk_size

        def normalised(name: str, parts: list[np.ndarray]) -> torch.Tensor:
            rows = np.concatenate([stats.normalize(name, p) for p in parts], axis=0)
            return torch.from_numpy(rows.astype(np.float32))

        self._qpos = normalised("qpos", [episode_state(e, cfg) for e in self.episodes])
        self._effort = normalised("effort", [e.effort[:, : cfg.effort_dim] for e in self.episodes])
        self._env: torch.Tensor | None = None
        if cfg.env_state_dim:
            self._env = normalised("env_state", [e.env_state for e in self.episodes])  # type: ignore[misc]
        # Action table: each episode's normalised actions, then k zero rows marked as pad.
        blocks, pads = [], []
        for episode in self.episodes:
            acts = stats.normalize("action", episode.action)
            blocks.append(np.concatenate([acts, np.zeros((k, cfg.action_dim))], axis=0))
            pads.append(np.concatenate([np.zeros(len(acts), bool), np.ones(k, bool)]))
        self._actions = torch.from_numpy(np.concatenate(blocks).astype(np.float32))
        self._action_pad = torch.from_numpy(np.concatenate(pads))
        block_starts = np.concatenate([[0], np.cumsum(lengths + k)[:-1]])
        episode_of, t_of = self.index[:, 0], self.index[:, 1]
        self._action_row = torch.from_numpy(block_starts[episode_of] + t_of)
        self._offsets = torch.arange(k)

    def _read_all_images(self, lengths: np.ndarray) -> torch.Tensor:
        cams = self.config.camera_names
        with h5py.File(self.paths[0], "r") as f:
            height, width = f[f"{layout.IMAGES_GROUP}/{cams[0]}"].shape[1:3]
        out = torch.empty((int(lengths.sum()), len(cams), height, width, 3), dtype=torch.uint8)
        row = 0
        for path, n in zip(self.paths, lengths, strict=True):
            with h5py.File(path, "r") as f:
                for c, cam in enumerate(cams):
                    dataset = f[f"{layout.IMAGES_GROUP}/{cam}"]
                    if dataset.shape[1:3] != (height, width):
                        raise ValueError(
                            f"{path.name}: camera {cam!r} is {dataset.shape[1:3]}, the first "
                            f"episode's is {(height, width)}; record one size per camera"
                        )
                    out[row : row + n, c] = torch.from_numpy(dataset[()])
            row += int(n)
        return out

    def _frame(self, episode: int, t: int) -> np.ndarray:
        file = self._files.get(episode)
        if file is None:
            file = self._files[episode] = h5py.File(self.paths[episode], "r")
        return np.stack(
            [file[f"{layout.IMAGES_GROUP}/{c}"][t] for c in self.config.camera_names], axis=0
        )

    def close(self) -> None:
        for file in self._files.values():
            file.close()
        self._files.clear()

    # --- batches ---------------------------------------------------------------------

    def _images_for(self, rows: torch.Tensor) -> torch.Tensor:
        """(B, N, H, W, 3) uint8 frames of the given sample rows."""
        if self._images is not None:
            return self._images[rows]
        frames = [self._frame(*map(int, self.index[int(i)])) for i in rows]
        return torch.from_numpy(np.stack(frames))

    def batch(
        self,
        indices: Sequence[int] | np.ndarray | torch.Tensor,
        device: torch.device,
        *,
        shift_px: int = 0,
    ) -> dict[str, torch.Tensor]:
        """Normalised tensors for the given sample indices (see ACTModel.forward).

        ``shift_px`` > 0 applies the random-shift augmentation to the frames while they
        are still uint8 (:func:`~gelloforce.learning.augment.random_shift_frames`:
        exactly ``random_shift`` of the float images, from the same RNG draws)."""
        rows = torch.as_tensor(np.asarray(indices, dtype=np.int64))
        chunk_rows = self._action_row[rows].unsqueeze(1) + self._offsets  # (B, k)
        out = {
            "qpos": self._qpos[rows].to(device),
            "effort": self._effort[rows].to(device),
            "actions": self._actions[chunk_rows].to(device),
            "is_pad": self._action_pad[chunk_rows].to(device),
        }
        if self.config.camera_names:
            images = random_shift_frames(self._images_for(rows).to(device), shift_px)
            out["images"] = images.permute(0, 1, 4, 2, 3).float().div(255.0)
        else:
            out["images"] = torch.zeros((len(rows), 0, 3, 1, 1), device=device)
        if self._env is not None:
            out["env_state"] = self._env[rows].to(device)
        return out

    def batch_per_sample(
        self, indices: Sequence[int] | torch.Tensor, device: torch.device
    ) -> dict[str, torch.Tensor]:
        """The first data path (a Python loop per sample), kept as the reference that
        :meth:`batch` must equal and as the benchmark's baseline."""
        cfg, stats = self.config, self.stats
        k = cfg.chunk_size
        qpos, effort, images, actions, is_pad, env = [], [], [], [], [], []
        for i in np.asarray(indices, dtype=np.int64):
            e, t = self.index[i]
            ep = self.episodes[e]
            qpos.append(stats.normalize("qpos", episode_state(ep, cfg)[t]))
            effort.append(stats.normalize("effort", ep.effort[t, : cfg.effort_dim]))
            if cfg.env_state_dim:
                env.append(stats.normalize("env_state", ep.env_state[t]))
            if cfg.camera_names:
                images.append(self._frame(int(e), int(t)))
            future = stats.normalize("action", ep.action[t : t + k])
            chunk = np.zeros((k, cfg.action_dim))
            chunk[: len(future)] = future
            pad = np.ones(k, dtype=bool)
            pad[: len(future)] = False
            actions.append(chunk)
            is_pad.append(pad)
        out = {
            "qpos": torch.tensor(np.stack(qpos), dtype=torch.float32, device=device),
            "effort": torch.tensor(np.stack(effort), dtype=torch.float32, device=device),
            "actions": torch.tensor(np.stack(actions), dtype=torch.float32, device=device),
            "is_pad": torch.tensor(np.stack(is_pad), device=device),
        }
        if cfg.camera_names:
            image_tensor = torch.from_numpy(np.stack(images)).to(device)
            out["images"] = image_tensor.permute(0, 1, 4, 2, 3).float().div(255.0)
        else:
            out["images"] = torch.zeros((len(qpos), 0, 3, 1, 1), device=device)
        if cfg.env_state_dim:
            out["env_state"] = torch.tensor(np.stack(env), dtype=torch.float32, device=device)
        return out


def episode_state(episode: Episode, config: ACTConfig) -> np.ndarray:
    """The (T, 8) state the model reads: follower or leader joints + gripper."""
    return episode.follower_qpos if config.state_source == "follower" else episode.qpos


def compute_stats(episodes: Sequence[Path], config: ACTConfig) -> NormStats:
    """Normalisation statistics over the given (training) episodes."""
    loaded = [load_episode(p, load_images=False) for p in episodes]
    arrays = {
        "qpos": [episode_state(e, config) for e in loaded],
        "effort": [e.effort[:, : config.effort_dim] for e in loaded],
        "action": [e.action for e in loaded],
    }
    if config.env_state_dim:
        missing = [e.path.name for e in loaded if e.env_state is None]
        if missing:
            raise ValueError(f"episodes without env_state: {missing[:3]}")
        arrays["env_state"] = [e.env_state for e in loaded if e.env_state is not None]
    return NormStats.from_arrays(arrays)
