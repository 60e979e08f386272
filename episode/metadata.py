"""Episode metadata: JSON-safe conversion and the defaults every episode carries."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata

import numpy as np

#: Keys the writer sets itself; a caller passing them would be overwritten silently.
RESERVED_KEYS = frozenset({"success", "num_steps", "duration_s", "measured_rate_hz", "complete"})


def rows_rate_hz(metadata: Mapping[str, object]) -> float | None:
    """The rate of an episode's rows: ``record_hz`` where the loop's recorder kept one
    tick in several (control.recorder: a 500 Hz loop recording at 50 Hz), else
    ``rate_hz`` (writers that keep every tick, at the loop's rate), else None. What turns
    rows into time (training's rollout rate, replay, exports, the rate check) reads this."""
    for key in ("record_hz", "rate_hz"):
        value = metadata.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if math.isfinite(value) and value > 0:
            return float(value)
    return None


def software_version() -> str:
    """The installed gelloforce version, or ``"unknown"`` when run from a bare checkout."""
    try:
        return importlib_metadata.version("gelloforce")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def _to_json_value(value: object) -> object:
    """Convert numpy scalars/arrays (common in calibration data) to plain JSON values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"metadata value of type {type(value).__name__} is not JSON-serialisable")


def to_json(metadata: Mapping[str, object]) -> str:
    """Serialise metadata, failing early (before recording) on values JSON cannot hold."""
    for key in metadata:
        if not isinstance(key, str):
            raise TypeError(f"metadata keys must be strings, got {key!r}")
    return json.dumps(dict(metadata), default=_to_json_value, allow_nan=True, sort_keys=True)


def with_defaults(
    metadata: Mapping[str, object],
    *,
    dof: int,
    effort_dof: int,
    cameras: Mapping[str, tuple[int, int]],
) -> dict[str, object]:
    """Return a copy of ``metadata`` with the fields every episode records filled in."""
    clash = RESERVED_KEYS.intersection(metadata)
    if clash:
        raise ValueError(f"metadata keys {sorted(clash)} are set by the writer, do not pass them")
    merged: dict[str, object] = {
        "software_version": software_version(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        # ACT's loader reads this attribute: a real recording's actions are taken one
        # step earlier (``utils.py``). Simulated recorders set True.
        "sim": False,
    }
    merged.update(metadata)
    merged["dof"] = dof
    merged["effort_dof"] = effort_dof
    merged["cameras"] = {name: list(hw) for name, hw in cameras.items()}
    rate = merged.get("rate_hz")
    if rate is not None and not (
        isinstance(rate, int | float) and math.isfinite(rate) and rate > 0
    ):
        raise ValueError(f"metadata rate_hz must be a positive number, got {rate!r}")
    return json.loads(to_json(merged))


def scalar_attrs(metadata: Mapping[str, object]) -> dict[str, str | int | float | bool]:
    """The scalar entries, written as plain HDF5 attributes so h5ls/h5dump show them."""
    return {
        key: value
        for key, value in metadata.items()
        if isinstance(value, str | int | float | bool) and value is not None
    }


def measured_rate_hz(num_steps: int, duration_s: float) -> float | None:
    """Rows per second between the first and the last timestamp (None: one row)."""
    if num_steps < 2 or not duration_s > 0:
        return None
    return float((num_steps - 1) / duration_s)
