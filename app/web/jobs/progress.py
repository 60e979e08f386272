"""Reading a job's ``progress.jsonl`` (one JSON object per line, appended by the job)."""

from __future__ import annotations

import json
from pathlib import Path

#: Keys a progress line may use for the same quantity; the first found wins.
_ALIASES: dict[str, tuple[str, ...]] = {
    "step": ("step", "iteration", "epoch"),
    "total_steps": ("total_steps", "num_steps", "steps"),
    "loss": ("loss", "train_loss"),
    "val_loss": ("val_loss", "validation_loss"),
    "eta_s": ("eta_s", "eta"),
}


def read_progress(path: Path, max_points: int = 500) -> list[dict[str, object]]:
    """All complete lines of ``path`` as dicts (the last ``max_points``); [] when absent.

    A line still being written (no trailing newline, or invalid JSON) is skipped rather
    than failing the request: the job appends while we read.
    """
    try:
        text = path.read_text()
    except (FileNotFoundError, IsADirectoryError):
        return []
    points: list[dict[str, object]] = []
    for line in text.splitlines()[-max_points:]:
        line = line.strip()
        if not line:
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(obj, dict):
            points.append(obj)
    return points


def summarize(points: list[dict[str, object]]) -> dict[str, object]:
    """The latest step, loss, val loss and ETA found in ``points`` (None where never given)."""
    summary: dict[str, object] = {key: None for key in _ALIASES}
    for point in points:
        for key, names in _ALIASES.items():
            for name in names:
                value = point.get(name)
                if isinstance(value, int | float) and not isinstance(value, bool):
                    summary[key] = value
                    break
    # An evaluation's rollouts (learning.evaluate writes one "rollout_end" line each):
    # its page shows rollouts and successes where a training shows its loss.
    ends = [p for p in points if p.get("event") == "rollout_end"]
    summary["rollouts_done"] = len(ends) if ends else None
    summary["successes"] = _number(ends[-1].get("successes")) if ends else None
    summary["rollouts_total"] = next(
        (_number(p.get("rollouts")) for p in reversed(points) if "rollouts" in p), None
    )
    summary["points"] = len(points)
    return summary


def _number(value: object) -> int | float | None:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return value
    return None
