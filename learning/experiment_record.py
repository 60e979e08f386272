"""An experiment's record: the small files that hold its answer and its cost, kept
where they outlive the machine that made them.

A Table I run takes longer than any one machine may be lent: the scratch folder with
its demonstrations (gigabytes of images) and checkpoints can vanish between sittings.
What must not vanish is small: each leg's evaluation and selection, the trainings'
progress files (their seconds), the recordings' seconds and summaries, the sittings'
ledger and the last board (a killed sitting's wall time), the report. :func:`save_record`
copies those into a durable folder (a results folder under version control), and
:func:`restore_record` brings them back into a fresh experiment folder, so that the same
command resumes there: a leg with an evaluation is not trained again and a task whose
legs are all evaluated is not recorded again (:func:`stages.is_done`); what is missing
(the demonstrations of a task with a leg left, a leg's checkpoint) is made again.

Restoring never overwrites: a file the folder already has wins, and the two append-only
ledgers are merged line by line, so saving and restoring in any order loses no sitting.
A recording's summary is saved but not restored into ``data/``: there it would claim
demonstrations that are not on this machine.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from gelloforce.learning.backends.board import STAGES_FILE
from gelloforce.learning.experiment import CONFIG_NAME
from gelloforce.learning.failure_modes import FAILURE_MODES_NAME
from gelloforce.learning.seed_ranges import range_differences, seed_ranges_of
from gelloforce.learning.stage_times import RECORD_TIMES, SITTINGS_FILE
from gelloforce.learning.stages import RUN_PROGRESS, SUMMARY_NAME

#: Files of the folder's top level that are part of the record, when present.
TOP_LEVEL = (
    CONFIG_NAME,
    SITTINGS_FILE,
    STAGES_FILE,
    "experiment_results.json",
    "experiment_cost.md",
    "table1.md",
    "table1.csv",
    "table1.png",
    FAILURE_MODES_NAME,
)
#: Append-only ledgers: merged line by line, never replaced.
LEDGERS = frozenset({SITTINGS_FILE, RECORD_TIMES})


class RecordError(ValueError):
    """The folder is not an experiment record, or belongs to another experiment."""


def record_paths(out: Path) -> list[str]:
    """The record's files present under the experiment folder ``out``, relative, sorted."""
    found = [name for name in TOP_LEVEL if (out / name).is_file()]
    for kind in ("eval", "selection"):
        found += [f"{kind}/{p.name}" for p in sorted((out / kind).glob("*.json"))]
    for task_dir in sorted((out / "data").glob("*")):
        for name in (RECORD_TIMES, SUMMARY_NAME):
            if (task_dir / name).is_file():
                found.append(f"data/{task_dir.name}/{name}")
    # A training's progress only once its leg is evaluated: restored without its
    # checkpoint, the progress of an unfinished training would be resumed from nothing.
    for evaluation in sorted((out / "eval").glob("*.json")):
        progress = f"runs/{evaluation.stem.replace('__', '/')}/{RUN_PROGRESS}"
        if (out / progress).is_file():
            found.append(progress)
    return sorted(found)


def save_record(out: str | Path, dest: str | Path) -> list[str]:
    """Copy ``out``'s record into ``dest`` (files replaced, ledgers merged); returns the
    relative paths written. Nothing in ``dest`` is deleted: legs saved from an earlier
    machine stay when this folder does not have them."""
    out, dest = Path(out), Path(dest)
    if not (out / CONFIG_NAME).is_file():
        raise RecordError(f"{out} is not an experiment folder (no {CONFIG_NAME})")
    if (dest / CONFIG_NAME).is_file():
        _check_same_experiment(dest / CONFIG_NAME, out / CONFIG_NAME)
    written = []
    for rel in record_paths(out):
        if rel == CONFIG_NAME and (dest / rel).is_file():
            changed = _merge_config(out / rel, dest / rel)
        else:
            changed = _copy(out / rel, dest / rel, replace=True)
        if changed:
            written.append(rel)
    return written


def restore_record(src: str | Path, out: str | Path) -> list[str]:
    """Copy the record in ``src`` into the experiment folder ``out`` where ``out`` lacks
    it (ledgers merged); returns the relative paths written."""
    src, out = Path(src), Path(out)
    if not (src / CONFIG_NAME).is_file():
        raise RecordError(f"{src} holds no experiment record (no {CONFIG_NAME})")
    if (out / CONFIG_NAME).is_file():
        _check_same_experiment(src / CONFIG_NAME, out / CONFIG_NAME)
    written = []
    for rel in record_paths(src):
        if rel.startswith("data/") and rel.endswith(SUMMARY_NAME):
            continue  # see the module's docstring
        if _copy(src / rel, out / rel, replace=False):
            written.append(rel)
    return written


def _check_same_experiment(kept: Path, other: Path) -> None:
    """Refuse to mix records of experiments with other seed ranges or rollout modes (as
    resuming refuses such a folder: learning.experiment._check_resume)."""
    try:
        a, b = json.loads(kept.read_text()), json.loads(other.read_text())
    except json.JSONDecodeError as exc:
        raise RecordError(f"cannot read an experiment config: {exc}") from None
    differences = range_differences(seed_ranges_of(a), seed_ranges_of(b))
    modes = (a.get("rollout_mode", "operator_hand"), b.get("rollout_mode", "operator_hand"))
    if modes[0] != modes[1]:
        differences.append(f"rollout mode {modes[0]} vs {modes[1]}")
    if differences:
        raise RecordError(
            f"{kept.parent} and {other.parent} are records of different experiments "
            f"({'; '.join(differences)})"
        )


def _merge_config(source: Path, target: Path) -> bool:
    """Replace the kept config by ``source``'s, its tasks joined to the kept ones. Since
    2026-12-25 ``run_experiment`` itself keeps every task of its folder in the config;
    a folder written by earlier code names its last call's tasks only, and an experiment
    run a task per sitting (table1_cpu_v6's frozen runner) would otherwise keep only its
    last task's name."""
    kept, new = json.loads(target.read_text()), json.loads(source.read_text())
    tasks = list(kept.get("tasks", []))
    new["tasks"] = tasks + [t for t in new.get("tasks", []) if t not in tasks]
    if new == kept:
        return False
    _write_atomic(target, json.dumps(new, indent=2))
    return True


def _copy(source: Path, target: Path, *, replace: bool) -> bool:
    """Copy one file; a ledger is merged instead. Returns whether ``target`` changed."""
    target.parent.mkdir(parents=True, exist_ok=True)
    if source.name in LEDGERS and target.is_file():
        merged = _merge_lines(target.read_text(), source.read_text())
        if merged == target.read_text():
            return False
        _write_atomic(target, merged)
        return True
    if target.is_file() and (not replace or target.read_bytes() == source.read_bytes()):
        return False
    tmp = target.with_name(target.name + ".tmp")
    shutil.copyfile(source, tmp)
    tmp.replace(target)
    return True


def _merge_lines(kept: str, new: str) -> str:
    """``kept``'s complete lines, then ``new``'s not already among them (a line cut
    short by a kill, with no newline, is dropped: the ledgers' readers skip it too)."""
    lines = [line for line in kept.splitlines(keepends=True) if line.endswith("\n")]
    seen = {line.strip() for line in lines}
    for line in new.splitlines(keepends=True):
        if line.endswith("\n") and line.strip() and line.strip() not in seen:
            lines.append(line)
            seen.add(line.strip())
    return "".join(lines)


def _write_atomic(target: Path, text: str) -> None:
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(target)
