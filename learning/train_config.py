"""Training run configuration (optimisation, schedule, bookkeeping), validated on creation."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from learning.split import VAL_FRACTION

#: Fields that may differ between a run and its resumption (they do not change the maths).
RESUMABLE_CHANGES = frozenset({"steps", "progress_bar", "log_every_steps", "snapshot_every_steps"})


@dataclass(frozen=True)
class TrainConfig:
    data_dir: str
    """Directory of episode files."""
    out_dir: str
    """Run directory: checkpoints, policy, progress.jsonl, loss_curve.png."""
    seed: int = 0
    steps: int = 300
    """Optimiser steps in total (a resumed run continues up to this)."""
    batch_size: int = 8
    lr: float = 1e-5
    lr_backbone: float = 1e-5
    weight_decay: float = 1e-4
    val_fraction: float = VAL_FRACTION
    val_every_steps: int = 50
    val_samples: int = 64
    """Fixed, seeded subset of validation samples evaluated each time (bounded cost)."""
    checkpoint_every_steps: int = 100
    log_every_steps: int = 10
    device: str = "cpu"
    """``cpu``, ``cuda`` or ``auto``."""
    max_preload_bytes: int = 8 * 1024**3
    progress_bar: bool = True
    successful_only: bool = True
    """Train on the episodes labelled successful only (a failed demonstration teaches the
    failure); False uses every finished episode."""
    snapshot_every_steps: int = 0
    """Keep the policy every this many steps in ``snapshots/`` (0: none), so a policy
    can be chosen by rollouts instead of by validation loss."""
    augment_shift_px: int = 0
    """Random-shift augmentation of training images (+- pixels, see learning/augment.py)."""

    def __post_init__(self) -> None:
        for name in (
            "steps",
            "batch_size",
            "val_every_steps",
            "val_samples",
            "checkpoint_every_steps",
            "log_every_steps",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("lr", "lr_backbone"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not isinstance(self.snapshot_every_steps, int) or self.snapshot_every_steps < 0:
            raise ValueError(
                f"snapshot_every_steps must be an integer >= 0, got {self.snapshot_every_steps}"
            )
        if not isinstance(self.augment_shift_px, int) or self.augment_shift_px < 0:
            raise ValueError(
                f"augment_shift_px must be an integer >= 0, got {self.augment_shift_px}"
            )
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def differences(self, other: TrainConfig) -> list[str]:
        """Fields that differ from ``other`` and would make a resumed run a different run."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [k for k in mine if k not in RESUMABLE_CHANGES and mine[k] != theirs[k]]
