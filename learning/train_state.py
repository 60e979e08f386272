"""What a training run is at a step boundary, and the two files it is written as.

``learning/train.py`` runs the loop; this module holds its state. A :class:`TrainState`
is the model, the optimiser, the batch sampler's generator, the step, the best
validation loss, the loss history and the running window of training losses. Two
payloads are made from it, each in one place:

- the **checkpoint** (:meth:`TrainState.checkpoint`): everything for an exact resume,
  the RNG states included (on the CPU a resumed run is bitwise the uninterrupted one);
- the **policy** (:meth:`TrainState.policy`): the weights with what a rollout needs to
  use them (configuration, normalisation, precision), nothing of the optimiser.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch

from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.act.model import ACTModel
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.train_config import TrainConfig

#: The losses averaged over the steps between two log lines.
LOSS_KEYS = ("loss", "l1", "kl")

#: One line of a run's loss history: ``step``, the window's mean losses, ``val_loss``
#: (None between validations) and ``val_l1`` at a validation.
HistoryRecord = dict[str, float | None]


@dataclass
class LossWindow:
    """Sums of the training losses since the last log line (saved in the checkpoint)."""

    sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(LOSS_KEYS, 0.0))
    count: int = 0

    def add(self, losses: dict[str, torch.Tensor]) -> None:
        for key in LOSS_KEYS:
            self.sums[key] += losses[key].item()
        self.count += 1

    def means(self) -> dict[str, float]:
        count = max(self.count, 1)
        return {key: self.sums[key] / count for key in LOSS_KEYS}

    def to_dict(self) -> dict[str, float]:
        """The checkpoint's ``window`` entry (the format every version has written)."""
        return {**self.sums, "count": self.count}

    @classmethod
    def from_dict(cls, data: Mapping[str, float]) -> LossWindow:
        return cls({key: float(data[key]) for key in LOSS_KEYS}, int(data["count"]))


@dataclass
class TrainState:
    """The run at a step boundary (see the module docstring)."""

    model: ACTModel
    optimizer: torch.optim.Optimizer
    sampler: torch.Generator
    step: int = 0
    best_val_loss: float = float("inf")
    history: list[HistoryRecord] = field(default_factory=list)
    window: LossWindow = field(default_factory=LossWindow)

    @classmethod
    def new(cls, model_cfg: ACTConfig, train_cfg: TrainConfig, device: torch.device) -> TrainState:
        """A fresh run: the model initialised from the seeded torch RNG, AdamW with the
        backbone at its own learning rate."""
        model = ACTModel(model_cfg).to(device)
        optimizer = torch.optim.AdamW(
            [
                {"params": model.other_parameters(), "lr": train_cfg.lr},
                {"params": model.backbone_parameters(), "lr": train_cfg.lr_backbone},
            ],
            weight_decay=train_cfg.weight_decay,
            # One fused kernel per parameter group instead of a loop of small ops: the same
            # update within float rounding (tests/learning/act/test_speed_equivalence.py).
            fused=True,
        )
        sampler = torch.Generator().manual_seed(train_cfg.seed)
        return cls(model, optimizer, sampler)

    def restore(self, payload: dict[str, Any], device: torch.device) -> None:
        """Continue from a checkpoint written by :meth:`checkpoint`."""
        self.model.load_state_dict(payload["model"])
        self.optimizer.load_state_dict(payload["optimizer"])
        torch.set_rng_state(payload["torch_rng"])
        self.sampler.set_state(payload["sampler_rng"])
        if device.type == "cuda" and "cuda_rng" in payload:
            torch.cuda.set_rng_state(payload["cuda_rng"])
        self.step = int(payload["step"])
        self.best_val_loss = float(payload["best_val_loss"])
        self.history = list(payload["history"])
        self.window = LossWindow.from_dict(payload["window"])

    def checkpoint(
        self,
        *,
        model_cfg: ACTConfig,
        train_cfg: TrainConfig,
        stats: NormStats,
        split: dict[str, list[str]],
        device: torch.device,
    ) -> dict[str, object]:
        """Everything an exact resume needs."""
        state: dict[str, object] = {
            "step": self.step,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "sampler_rng": self.sampler.get_state(),
            "model_config": model_cfg.to_dict(),
            "train_config": train_cfg.to_dict(),
            "norm_stats": stats.to_dict(),
            "split": split,
            "best_val_loss": self.best_val_loss,
            "history": self.history,
            "window": self.window.to_dict(),
        }
        if device.type == "cuda":
            state["cuda_rng"] = torch.cuda.get_rng_state()
        return state

    def policy(
        self, stats: NormStats, val_loss: float, precision: str = "fp32"
    ) -> dict[str, object]:
        """The weights and what a rollout needs to use them."""
        return policy_payload(self.model, stats, self.step, val_loss, precision)


def policy_payload(
    model: ACTModel, stats: NormStats, step: int, val_loss: float, precision: str = "fp32"
) -> dict[str, object]:
    """A policy file's contents (also written for models trained outside a TrainState)."""
    return {
        "precision": precision,
        "model": model.state_dict(),
        "model_config": model.config.to_dict(),
        "norm_stats": stats.to_dict(),
        "step": step,
        "val_loss": val_loss,
    }
