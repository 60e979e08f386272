"""Progress as JSON lines (RUN/progress.jsonl), one object per line, for the job runner."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Protocol

PROGRESS_NAME = "progress.jsonl"


class ProgressBar(Protocol):
    """What gelloforce uses of a tqdm bar (tqdm ships no types)."""

    n: int

    def update(self, n: int = 1) -> object: ...

    def set_postfix(self, **values: object) -> None: ...

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None: ...

    def close(self) -> None: ...


def _clean(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN/inf
    return value


class ProgressLog:
    """Append-only JSON-lines file, flushed per line so a follower sees each record."""

    def __init__(self, run_dir: Path, *, resume_step: int | None = None) -> None:
        self.path = run_dir / PROGRESS_NAME
        if resume_step is not None and self.path.exists():
            # Drop records past the checkpoint: the resumed run writes them again.
            kept = []
            for line in self.path.read_text().splitlines():
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:  # a line cut short by a kill
                    continue
                if record.get("step", 0) <= resume_step:
                    kept.append(line)
            self.path.write_text("".join(f"{line}\n" for line in kept))
        elif resume_step is None:
            self.path.write_text("")
        self._handle = self.path.open("a", encoding="utf-8")

    def write(self, event: str, **fields: object) -> None:
        record = {"event": event, **{k: _clean(v) for k, v in fields.items()}}
        self._handle.write(json.dumps(record) + "\n")
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


def read_progress(run_dir: Path) -> list[dict[str, object]]:
    """All complete records of a run's progress file."""
    path = Path(run_dir) / PROGRESS_NAME
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records
