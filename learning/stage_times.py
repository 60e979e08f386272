"""What an experiment cost, read back from what its stages and sittings left behind.

A Table I run takes many hours and is run in several sittings: killed (a session
ends, a machine goes away), then resumed leg by leg. A killed sitting returns nothing
to the driver, so a report that only adds up what the driver was told knows the cost
of the last sitting, not of the experiment. The seconds are therefore kept where the
work itself is, and are published and reused with it by any backend:

- a recording call that recorded new episodes appends its seconds to
  ``data/<task>/stage_times.jsonl`` (one killed part-way keeps its episodes, locally,
  but not their seconds);
- a training's ``progress.jsonl`` already holds every segment's ``elapsed_s`` (a
  segment starts at each ``start`` record; a resumed training adds one);
- an evaluation's ``eval/<leg>.json`` holds the seconds of its report rollouts and of
  its selection (``timings_s``; the selection's only when it ran whole in that call: a
  resumed one knows only its last part). Rollouts killed part-way are run again; their
  first, lost part is not counted.

The sittings themselves: the stage board's snapshot says when its sitting started
(``sitting_started_at``) and is rewritten even when nothing moved (``updated_at``:
every second locally, every 10 s on Ray), so the next sitting reads the last snapshot
into ``experiment_sittings.jsonl``: the wall time of a killed sitting is known to
within that.

All of it is wall-clock time: a process stopped with SIGSTOP (to time a benchmark
on an otherwise idle machine) keeps counting, which the report must say.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import TYPE_CHECKING, TypedDict

from gelloforce.learning.backends.board import STAGES_FILE
from gelloforce.learning.stages import RUN_PROGRESS

if TYPE_CHECKING:
    from pathlib import Path

    from gelloforce.learning.stages import Stage
    from gelloforce.learning.storage import Storage

#: Per recording task: one JSON line per call that finished, ``{"seconds", "finished_at"}``.
RECORD_TIMES = "stage_times.jsonl"
#: Beside the report: one JSON line per sitting, :class:`Sitting`.
SITTINGS_FILE = "experiment_sittings.jsonl"


class Sitting(TypedDict):
    """One call of the experiment, from its start to the last sign of it."""

    started_at: float
    last_seen: float
    wall_s: float
    finished: bool
    """Whether it reached its report; False: it was killed, or ended on an error."""


def training_seconds(progress_text: str) -> float:
    """What a training cost over all its segments (one per call, each opened by a
    ``start`` record): a segment that ended (``done`` / ``interrupted``) counts its
    ``wall_s``; one killed part-way counts its ``setup_s`` plus its last step's
    ``elapsed_s``. Files written before ``setup_s`` / ``wall_s`` existed count the
    loop's ``elapsed_s`` only."""
    total, segment, setup = 0.0, 0.0, 0.0
    for line in progress_text.splitlines():
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill
        if record.get("event") == "start":
            total, segment = total + setup + segment, 0.0
            setup = float(record["setup_s"]) if _is_number(record.get("setup_s")) else 0.0
        elif _is_number(record.get("wall_s")):
            setup, segment = 0.0, float(record["wall_s"])
        elif _is_number(record.get("elapsed_s")):
            segment = float(record["elapsed_s"])
    return total + setup + segment


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def add_recording_seconds(data_dir: Path, seconds: float) -> None:
    """Append one finished recording call's seconds (a stage writes it; see module)."""
    data_dir.mkdir(parents=True, exist_ok=True)
    line = json.dumps({"seconds": seconds, "finished_at": time.time()})
    with (data_dir / RECORD_TIMES).open("a") as f:
        f.write(line + "\n")


def stored_seconds(stage: Stage, storage: Storage) -> dict[str, float]:
    """The seconds ``stage`` cost in every sitting, by timing key (empty: none known)."""
    if stage.leg is None:
        path = f"data/{stage.task}/{RECORD_TIMES}"
        if not storage.exists(path):
            return {}
        seconds = []
        for line in storage.read_text(path).splitlines():
            try:
                seconds.append(float(json.loads(line)["seconds"]))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                continue  # a line cut short by a kill, or blank
        return {stage.key: sum(seconds)} if seconds else {}
    if stage.kind == "train":
        path = f"runs/{stage.leg.tag}/{RUN_PROGRESS}"
        if not storage.exists(path):
            return {}
        return {stage.key: training_seconds(storage.read_text(path))}
    path = f"eval/{stage.leg.file_name}.json"
    if not storage.exists(path):
        return {}
    timings = json.loads(storage.read_text(path)).get("timings_s", {})
    return {str(k): float(v) for k, v in timings.items()}


def experiment_seconds(stages: list[Stage], storage: Storage) -> dict[str, float]:
    """Every stage's cost over all sittings, by timing key."""
    seconds: dict[str, float] = {}
    for stage in stages:
        seconds.update(stored_seconds(stage, storage))
    return seconds


def sittings(storage: Storage) -> list[Sitting]:
    """The sittings recorded so far, oldest first."""
    if not storage.exists(SITTINGS_FILE):
        return []
    return _parse_sittings(storage.read_text(SITTINGS_FILE))


def _parse_sittings(text: str) -> list[Sitting]:
    found: dict[float, Sitting] = {}
    for line in text.splitlines():
        if line.strip():
            sitting: Sitting = json.loads(line)
            # The same start twice: a killed sitting seen again is the same sitting; keep
            # the later record of it (a finished one supersedes a heartbeat).
            found[sitting["started_at"]] = sitting
    return sorted(found.values(), key=lambda s: s["started_at"])


def record_sitting(storage: Storage, started_at: float, last_seen: float, finished: bool) -> None:
    """Add one sitting to :data:`SITTINGS_FILE` (unless it is there, finished, already)."""
    text = storage.read_text(SITTINGS_FILE) if storage.exists(SITTINGS_FILE) else ""
    known = {s["started_at"]: s for s in _parse_sittings(text)}
    if started_at in known and known[started_at]["finished"]:
        return
    sitting: Sitting = {
        "started_at": started_at,
        "last_seen": last_seen,
        "wall_s": max(0.0, last_seen - started_at),
        "finished": finished,
    }
    storage.write_text(SITTINGS_FILE, text + json.dumps(sitting) + "\n")


def close_previous_sitting(storage: Storage) -> None:
    """Before a sitting starts: the last one's start and last heartbeat, from the status
    file it left (a board written before sittings were kept has no start: skipped)."""
    if not storage.exists(STAGES_FILE):
        return
    try:
        snapshot = json.loads(storage.read_text(STAGES_FILE))
    except json.JSONDecodeError:
        return  # the status file is rewritten in one move; a torn one is not ours
    started = snapshot.get("sitting_started_at")
    if isinstance(started, int | float):
        record_sitting(storage, float(started), float(snapshot["updated_at"]), finished=False)


def describe_cost(seconds: dict[str, float], every_sitting: list[Sitting]) -> str:
    """The report's paragraph on what the experiment cost (Markdown)."""
    killed = sum(not s["finished"] for s in every_sitting)
    total_h = sum(s["wall_s"] for s in every_sitting) / 3600
    parts = []
    for kind, name in (
        ("record", "recording"),
        ("train", "training"),
        ("select", "selection rollouts"),
        ("eval", "report rollouts"),
    ):
        values = [v for k, v in seconds.items() if k.startswith(f"{kind}/")]
        if values:
            median = statistics.median(values) / 60
            parts.append(
                f"{name} {sum(values) / 3600:.2f} h over {len(values)} (median {median:.1f} min)"
            )
    return (
        f"Cost: {total_h:.2f} h of wall time over {len(every_sitting)} sitting(s)"
        + (f" ({killed} ended early and resumed)" if killed else "")
        + ". Stage times summed (stages running side by side add up to more than the "
        "wall time; a stage whose time was not kept is left out): "
        + ("; ".join(parts) or "none kept")
        + ". All wall-clock, including any time the processes were stopped (SIGSTOP); "
        "sittings of a folder begun before these records existed are not counted.\n"
    )
