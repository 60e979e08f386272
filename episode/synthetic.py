"""Synthetic demonstrations for tests, benchmarks and quick runs without a simulator.

Each episode is a smooth joint trajectory with a per-episode random phase; the camera
images show a coloured square whose position follows two of the joints (so the image
carries state information), and tau_ext follows the trajectory's phase (so force is
informative too). They go through the real :class:`EpisodeWriter`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gelloforce.episode.step import EpisodeStep
from gelloforce.episode.writer import EpisodeWriter

DOF = 8  # 7 Panda joints + gripper, as recorded from GELLO
RATE_HZ = 50.0


def synthetic_image(height: int, width: int, u: float, v: float, hue: int) -> np.ndarray:
    """A dark image with a square at normalised position (u, v) in [0, 1]^2."""
    image = np.full((height, width, 3), 20, dtype=np.uint8)
    side = max(2, min(height, width) // 5)
    row = int(round(np.clip(v, 0.0, 1.0) * (height - side)))
    col = int(round(np.clip(u, 0.0, 1.0) * (width - side)))
    color = np.array([(255, 60, 60), (60, 255, 60), (60, 60, 255)][hue % 3], dtype=np.uint8)
    image[row : row + side, col : col + side] = color
    return image


def write_synthetic_episode(
    directory: str | os.PathLike[str],
    episode: int | str,
    *,
    num_steps: int = 60,
    cameras: Sequence[str] = ("top",),
    image_hw: tuple[int, int] = (48, 64),
    seed: int = 0,
    success: bool = True,
    rate_hz: float = RATE_HZ,
) -> Path:
    """Write one synthetic episode, recorded at ``rate_hz``, with the real writer and
    return its path."""
    rng = np.random.default_rng(seed)
    phase0 = rng.uniform(0, 2 * np.pi)
    amplitude = rng.uniform(0.3, 0.6, size=DOF)
    freq_hz = rng.uniform(0.3, 0.5)
    dt = 1.0 / rate_hz
    metadata = {
        "task": "synthetic",
        "controller": "fp",
        "k_f": 0.5,
        "rate_hz": rate_hz,
        "seed": seed,
        "sim": True,
        "calibration": {"joint_offsets_rad": [0.0] * DOF, "joint_signs": [1] * DOF},
    }

    def qpos_at(t_s: float) -> np.ndarray:
        q = amplitude * np.sin(2 * np.pi * freq_hz * t_s + phase0 + np.arange(DOF))
        q[-1] = 0.5 + 0.5 * np.sin(2 * np.pi * freq_hz * t_s + phase0)  # gripper fraction
        return q

    with EpisodeWriter(directory, episode, {c: image_hw for c in cameras}, DOF, metadata) as writer:
        for i in range(num_steps):
            t_s = i * dt
            q = qpos_at(t_s)
            q_next = qpos_at(t_s + dt)
            phase = 2 * np.pi * freq_hz * t_s + phase0
            tau = 3.0 * np.sin(phase) * np.linspace(1.0, 0.3, DOF - 1)
            images = {
                cam: synthetic_image(
                    *image_hw, u=0.5 + 0.8 * q[0], v=0.5 + 0.8 * q[1 + k % (DOF - 2)], hue=k
                )
                for k, cam in enumerate(cameras)
            }
            writer.append(
                EpisodeStep(
                    qpos=q,
                    qvel=(q_next - q) / dt,
                    tau_ext_nm=tau,
                    action=q_next,
                    follower_qpos=q - 0.01,
                    follower_qvel=(q_next - q) / dt,
                    leader_present_current_ma=-38.0 * np.r_[tau, 0.0],
                    leader_goal_current_ma=-40.0 * np.r_[tau, 0.0],
                    leader_torque_nm=-0.5 * np.r_[tau, 0.0],
                    timestamp_s=t_s,
                    images=images,
                    tau_ext_true_nm=tau * 0.9,
                    env_state=np.array([np.cos(phase), np.sin(phase), amplitude[0]]),
                )
            )
        return writer.finish(success=success)


def write_synthetic_dataset(
    directory: str | os.PathLike[str],
    num_episodes: int,
    *,
    num_steps: int = 60,
    cameras: Sequence[str] = ("top",),
    image_hw: tuple[int, int] = (48, 64),
    seed: int = 0,
) -> list[Path]:
    """Write ``num_episodes`` synthetic episodes with seeds ``seed, seed+1, ...``."""
    return [
        write_synthetic_episode(
            directory,
            i,
            num_steps=num_steps,
            cameras=cameras,
            image_hw=image_hw,
            seed=seed + i,
            success=i % 5 != 4,
        )
        for i in range(num_episodes)
    ]
