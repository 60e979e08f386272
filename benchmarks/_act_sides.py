"""The two ACT implementations under one small interface, for benchmarks/act_speed.py.

Each side builds the same network (the paper's ACT: ResNet18 from random weights, hidden
512, feed-forward 3200, 4 encoder / 1 decoder / 4 CVAE-encoder layers, latent 32, chunk 50)
over two cameras, the 8-d joint state and a 7-d extra token (our tau_ext token; LeRobot's
``observation.environment_state``), and offers a training step and a per-tick ``act`` with
temporal ensembling (a model query every tick). LeRobot is optional: it is imported only
here, from the ``lerobot-bench`` extra (installed ``--no-deps`` over this project's torch,
see benchmarks/install_lerobot.sh), and never by the package itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel, act_loss
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.act.precision import autocast
from gelloforce.learning.policy import ACTPolicy

CAMERAS = ("top", "wrist")
STATE_DIM, EXTRA_DIM, ACTION_DIM, CHUNK = 8, 7, 8, 50
BATCH = 8
ENSEMBLE_DECAY = 0.01


@dataclass
class Side:
    """One implementation, ready to time."""

    name: str
    train_step: Callable[[], None]
    act: Callable[[], None]
    reset: Callable[[], None]
    parameters: int


def _inputs(hw: tuple[int, int], seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    height, width = hw
    return {
        "qpos": rng.normal(size=(BATCH, STATE_DIM)).astype(np.float32),
        "extra": rng.normal(size=(BATCH, EXTRA_DIM)).astype(np.float32),
        "images": rng.random((BATCH, len(CAMERAS), 3, height, width), dtype=np.float32),
        "actions": rng.normal(size=(BATCH, CHUNK, ACTION_DIM)).astype(np.float32),
        "frame": rng.integers(0, 255, (height, width, 3), dtype=np.uint8),
    }


def gelloforce_side(
    hw: tuple[int, int], precision: str, fused_adamw: bool = True, label: str | None = None
) -> Side:
    """gelloforce's ACT as ``gelloforce train`` runs it (AdamW, autocast at ``precision``)."""
    config = preset("paper").model.replace(
        camera_names=CAMERAS, inputs="position+force", backbone_norm="frozen_bn"
    )
    torch.manual_seed(0)
    model = ACTModel(config)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=1e-5, weight_decay=1e-4, fused=fused_adamw or None
    )
    x = _inputs(hw)
    qpos, extra = torch.from_numpy(x["qpos"]), torch.from_numpy(x["extra"])
    images, actions = torch.from_numpy(x["images"]), torch.from_numpy(x["actions"])
    is_pad = torch.zeros(BATCH, CHUNK, dtype=torch.bool)

    def train_step() -> None:
        model.train()
        with autocast("cpu", precision):
            out = model(qpos, images, extra, actions, is_pad)
        loss = act_loss(out, actions, is_pad, config.kl_weight)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    rng = np.random.default_rng(0)
    stats = NormStats.from_arrays(
        {
            "qpos": [rng.normal(size=(10, STATE_DIM))],
            "effort": [rng.normal(size=(10, EXTRA_DIM))],
            "action": [rng.normal(size=(10, ACTION_DIM))],
        }
    )
    policy = ACTPolicy(model, stats, ensemble_decay=ENSEMBLE_DECAY, precision=precision)
    frames = {cam: x["frame"] for cam in CAMERAS}
    q0, e0 = x["qpos"][0].astype(np.float64), x["extra"][0].astype(np.float64)

    def act() -> None:
        policy.act(q0, frames, e0)

    return Side(
        label or f"gelloforce {precision}",
        train_step,
        act,
        policy.reset,
        sum(p.numel() for p in model.parameters()),
    )


def lerobot_available() -> bool:
    try:
        import lerobot.policies.act.modeling_act  # noqa: F401
    except ImportError:
        return False
    return True


def lerobot_side(hw: tuple[int, int]) -> Side:
    """LeRobot's ACT (``lerobot.policies.act``) as its training script runs it: AdamW with
    its preset, gradient clipping at 10, ``select_action`` with temporal ensembling."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig as LeRobotACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy as LeRobotACTPolicy

    height, width = hw
    features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
        "observation.environment_state": PolicyFeature(FeatureType.ENV, (EXTRA_DIM,)),
        **{
            f"observation.images.{cam}": PolicyFeature(FeatureType.VISUAL, (3, height, width))
            for cam in CAMERAS
        },
    }
    config = LeRobotACTConfig(
        input_features=features,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
        chunk_size=CHUNK,
        n_action_steps=1,
        temporal_ensemble_coeff=ENSEMBLE_DECAY,
        pretrained_backbone_weights=None,
        device="cpu",
    )
    torch.manual_seed(0)
    policy = LeRobotACTPolicy(config)
    optimizer = torch.optim.AdamW(
        policy.get_optim_params(), lr=config.optimizer_lr, weight_decay=1e-4
    )
    x = _inputs(hw)
    batch = {
        "observation.state": torch.from_numpy(x["qpos"]),
        "observation.environment_state": torch.from_numpy(x["extra"]),
        "action": torch.from_numpy(x["actions"]),
        "action_is_pad": torch.zeros(BATCH, CHUNK, dtype=torch.bool),
        **{
            f"observation.images.{cam}": torch.from_numpy(x["images"][:, i])
            for i, cam in enumerate(CAMERAS)
        },
    }

    def train_step() -> None:
        policy.train()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        optimizer.step()

    def act() -> None:
        # What LeRobot's preprocessor hands the policy: float images in [0, 1], batch of 1.
        frame = torch.from_numpy(x["frame"]).permute(2, 0, 1).float().div(255.0).unsqueeze(0)
        observation = {
            "observation.state": torch.from_numpy(x["qpos"][:1]),
            "observation.environment_state": torch.from_numpy(x["extra"][:1]),
            **{f"observation.images.{cam}": frame for cam in CAMERAS},
        }
        policy.select_action(observation)

    return Side(
        "lerobot", train_step, act, policy.reset, sum(p.numel() for p in policy.parameters())
    )


def time_training(side: Side, steps: int) -> float:
    """Samples/s over ``steps`` training steps after one warm-up step."""
    side.train_step()
    start = time.perf_counter()
    for _ in range(steps):
        side.train_step()
    return BATCH * steps / (time.perf_counter() - start)


def time_inference(side: Side, steps: int) -> np.ndarray:
    """Per-tick ``act`` latencies (ms) over ``steps`` ticks after two warm-up ticks."""
    side.reset()
    side.act()
    side.act()
    latencies = []
    for _ in range(steps):
        start = time.perf_counter()
        side.act()
        latencies.append(time.perf_counter() - start)
    return 1e3 * np.asarray(latencies)
