"""Training run configuration (optimisation, schedule, bookkeeping), validated on creation."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

from gelloforce.learning.act.precision import PRECISIONS
from gelloforce.learning.split import VAL_FRACTION

#: Learning-rate schedules: ``constant`` (ACT's) or ``cosine`` (linear warm-up, then a
#: cosine decay to ``lr_final_fraction`` of the base rate at the last step).
LR_SCHEDULES: tuple[str, ...] = ("constant", "cosine")

#: Fields that may differ between a run and its resumption (they do not change the maths).
RESUMABLE_CHANGES = frozenset({"steps", "progress_bar", "log_every_steps", "snapshot_every_steps"})
#: Fields that name folders: the same folder reached another way (through a link) is
#: the same run (the checkpoint keeps the episodes' paths, which resolve to the same
#: files). A relative path resolves against today's working directory.
PATH_FIELDS = frozenset({"data_dir", "out_dir"})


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
    skip_invalid_episodes: bool = False
    """Train on the finished episodes even when some episode files in ``data_dir`` are
    not (unreadable, or without the completion marker: a damaged copy). Off, such files
    stop training before it starts: skipping them would shrink the dataset unseen."""
    snapshot_every_steps: int = 0
    """Keep the policy every this many steps in ``snapshots/`` (0: none), so a policy
    can be chosen by rollouts instead of by validation loss."""
    augment_shift_px: int = 0
    """Random-shift augmentation of training images (+- pixels, see learning/augment.py)."""
    precision: str = "fp32"
    """``fp32``, ``bf16`` or ``auto`` (see learning/act/precision.py): bf16 autocast pays
    at the paper's image size on hardware with bf16 units; ``fp32`` is bitwise
    reproducible on the CPU."""
    lr_schedule: str = "constant"
    """One of :data:`LR_SCHEDULES`. A constant rate leaves the weights jittering at the
    scale of its last steps; decaying it lets the last part of a from-scratch run settle
    on precise actions (docs/learning.md, "The recipe")."""
    warmup_steps: int = 0
    """Linear warm-up from 0 over this many steps (``cosine`` only)."""
    lr_final_fraction: float = 0.05
    """``cosine``: rate at the last step as a fraction of the base rate."""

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
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if not isinstance(self.warmup_steps, int) or not 0 <= self.warmup_steps < self.steps:
            raise ValueError(
                f"warmup_steps must be an integer in [0, steps), got {self.warmup_steps}"
            )
        if not 0.0 <= self.lr_final_fraction <= 1.0:
            raise ValueError(f"lr_final_fraction must be in [0, 1], got {self.lr_final_fraction}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    def lr_factor(self, step: int) -> float:
        """Multiplier of the base learning rates for optimiser step ``step`` (0-based).

        A pure function of the step, so a resumed run follows the same schedule with no
        scheduler state to save."""
        if self.lr_schedule == "constant":
            return 1.0
        if step < self.warmup_steps:
            return (step + 1) / self.warmup_steps
        span = max(self.steps - self.warmup_steps - 1, 1)
        progress = min((step - self.warmup_steps) / span, 1.0)
        low = self.lr_final_fraction
        return low + (1.0 - low) * 0.5 * (1.0 + math.cos(math.pi * progress))

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    def differences(self, other: TrainConfig) -> list[str]:
        """Fields that differ from ``other`` and would make a resumed run a different run."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [
            k
            for k in mine
            if k not in RESUMABLE_CHANGES
            and mine[k] != theirs[k]
            and not (k in PATH_FIELDS and _same_folder(str(mine[k]), str(theirs[k])))
        ]


def _same_folder(a: str, b: str) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)
