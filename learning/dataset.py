"""Training samples for ACT: (qpos, images, effort) at step t and the chunk a[t : t+k].

Low-dimensional arrays of every episode are held in memory (small); images are held in
memory when they fit ``max_preload_bytes`` and otherwise read frame by frame from the
HDF5 files (one chunk per frame), so paper-sized datasets with several cameras train
with bounded memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np
import torch

from learning.act.config import ACTConfig
from learning.act.normalization import NormStats
from learning.episode import layout
from learning.episode.reader import Episode, load_episode


class ChunkDataset:
    """All (episode, t) pairs of some episodes, returned as normalised batches."""

    def __init__(
        self,
        episodes: Sequence[Path],
        config: ACTConfig,
        stats: NormStats,
        *,
        max_preload_bytes: int = 2 * 1024**3,
    ) -> None:
        if not episodes:
            raise ValueError("no episodes")
        self.config = config
        self.stats = stats
        self.paths = list(episodes)
        self.episodes: list[Episode] = [load_episode(p, load_images=False) for p in self.paths]
        self._check_compatible()
        image_bytes = 0
        with h5py.File(self.paths[0], "r") as f:
            frame_bytes = sum(
                int(np.prod(f[f"{layout.IMAGES_GROUP}/{c}"].shape[1:])) for c in config.camera_names
            )
        image_bytes = frame_bytes * sum(e.num_steps for e in self.episodes)
        self._images: list[np.ndarray] | None = None  # per episode (T, N, H, W, 3)
        self._files: dict[int, h5py.File] = {}
        if image_bytes <= max_preload_bytes:
            self._images = [self._read_all_images(p) for p in self.paths]
        self.index = np.array(
            [(e, t) for e, ep in enumerate(self.episodes) for t in range(ep.num_steps)],
            dtype=np.int64,
        )

    def __len__(self) -> int:
        return len(self.index)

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

    def _read_all_images(self, path: Path) -> np.ndarray:
        with h5py.File(path, "r") as f:
            views = [f[f"{layout.IMAGES_GROUP}/{c}"][()] for c in self.config.camera_names]
        return np.stack(views, axis=1)

    def _frame(self, episode: int, t: int) -> np.ndarray:
        if self._images is not None:
            return self._images[episode][t]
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

    def batch(self, indices: Sequence[int] | torch.Tensor, device: torch.device) -> dict:
        """Normalised tensors for the given sample indices (see ACTModel.forward)."""
        cfg, stats = self.config, self.stats
        k = cfg.chunk_size
        qpos, effort, images, actions, is_pad = [], [], [], [], []
        for i in np.asarray(indices, dtype=np.int64):
            e, t = self.index[i]
            ep = self.episodes[e]
            qpos.append(stats.normalize("qpos", episode_state(ep, cfg)[t]))
            effort.append(stats.normalize("effort", ep.effort[t, : cfg.effort_dim]))
            images.append(self._frame(e, t))
            future = stats.normalize("action", ep.action[t : t + k])
            chunk = np.zeros((k, cfg.action_dim))
            chunk[: len(future)] = future
            pad = np.ones(k, dtype=bool)
            pad[: len(future)] = False
            actions.append(chunk)
            is_pad.append(pad)
        image_tensor = torch.from_numpy(np.stack(images)).to(device)  # (B, N, H, W, 3) uint8
        return {
            "qpos": torch.tensor(np.stack(qpos), dtype=torch.float32, device=device),
            "effort": torch.tensor(np.stack(effort), dtype=torch.float32, device=device),
            "images": image_tensor.permute(0, 1, 4, 2, 3).float().div(255.0),
            "actions": torch.tensor(np.stack(actions), dtype=torch.float32, device=device),
            "is_pad": torch.tensor(np.stack(is_pad), device=device),
        }


def episode_state(episode: Episode, config: ACTConfig) -> np.ndarray:
    """The (T, 8) state the model reads: follower or leader joints + gripper."""
    return episode.follower_qpos if config.state_source == "follower" else episode.qpos


def compute_stats(episodes: Sequence[Path], config: ACTConfig) -> NormStats:
    """Normalisation statistics over the given (training) episodes."""
    loaded = [load_episode(p, load_images=False) for p in episodes]
    return NormStats.from_arrays(
        {
            "qpos": [episode_state(e, config) for e in loaded],
            "effort": [e.effort[:, : config.effort_dim] for e in loaded],
            "action": [e.action for e in loaded],
        }
    )
