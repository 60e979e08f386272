"""Checkpoint and policy files of a run, written atomically (tmp file + rename)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

CHECKPOINT_NAME = "checkpoint_last.pt"  # full training state, for resume
BEST_POLICY_NAME = "policy_best.pt"  # weights with the lowest validation loss
LAST_POLICY_NAME = "policy_last.pt"  # weights after the last step
FORMAT_VERSION = 1


def save_atomic(payload: Mapping[str, object], path: Path) -> None:
    """torch.save to ``path`` such that a crash leaves the old file or the new, never half."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format_version": FORMAT_VERSION, **payload}, tmp)
    with open(tmp, "rb+") as handle:
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def load(path: Path, device: torch.device | str = "cpu") -> dict[str, Any]:
    """Load a file written by :func:`save_atomic` (tensors, dicts, lists only).

    Its values are untyped: an unpickled dict whose entries (a checkpoint's or a
    policy's, see :mod:`gelloforce.learning.train_state`) its readers take as they are."""
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found")
    payload = torch.load(path, map_location=device, weights_only=True)
    if payload.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported checkpoint format {payload.get('format_version')}")
    return payload


SNAPSHOT_DIR = "snapshots"  # policy_step<N>.pt every TrainConfig.snapshot_every_steps


def snapshot_name(step: int) -> str:
    return f"policy_step{step}.pt"


def snapshot_steps(run_dir: Path) -> list[int]:
    """Steps of the policy snapshots a run kept, ascending."""
    folder = Path(run_dir) / SNAPSHOT_DIR
    steps = []
    for path in folder.glob("policy_step*.pt"):
        digits = path.stem.removeprefix("policy_step")
        if digits.isdigit():
            steps.append(int(digits))
    return sorted(steps)


def policy_path(run_dir: Path, which: str = "best") -> Path:
    """The policy file to deploy: ``best`` (falls back to ``last``), ``last``, or
    ``step<N>`` (a snapshot kept during training)."""
    if which.startswith("step") and which[4:].isdigit():
        path = Path(run_dir) / SNAPSHOT_DIR / snapshot_name(int(which[4:]))
        if not path.is_file():
            raise FileNotFoundError(f"no snapshot {path} (kept: {snapshot_steps(run_dir)})")
        return path
    names = {"best": [BEST_POLICY_NAME, LAST_POLICY_NAME], "last": [LAST_POLICY_NAME]}
    if which not in names:
        raise ValueError(f"which must be one of {sorted(names)}, got {which!r}")
    for name in names[which]:
        if (run_dir / name).is_file():
            return run_dir / name
    raise FileNotFoundError(f"no trained policy in {run_dir} (expected {names[which][0]})")
