"""Checkpoint and policy files of a run, written atomically (tmp file + rename)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

# Where a run keeps its snapshots is part of its files; the names live with the policy
# choice (torch-free) and are re-exported here for the readers of a run.
from gelloforce.learning.policy_choice import DEFAULT_POLICY, SELECTED, reported_policy
from gelloforce.learning.policy_choice import SNAPSHOT_DIR as SNAPSHOT_DIR
from gelloforce.learning.policy_choice import snapshot_name as snapshot_name
from gelloforce.learning.policy_choice import snapshot_steps as snapshot_steps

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


def policy_path(run_dir: Path, which: str = DEFAULT_POLICY) -> Path:
    """The policy file to deploy: ``best`` (falls back to ``last``), ``last``,
    ``step<N>`` (a snapshot kept during training) or ``selected`` (the one the run's
    experiment reported, :func:`learning.policy_choice.reported_policy`)."""
    if which == SELECTED:
        which = reported_policy(run_dir)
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
