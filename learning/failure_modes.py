"""How the rollouts of Table I failed, per task and input set: the table says how often,
this says how.

Every simulated rollout that fails carries its task's description of the failure
(``SimTask.describe_failure``: "the handle was hardly turned (0 % of the release): still
latched", "the drawer opened 4 cm of the 15 needed"). Their numbers differ from rollout
to rollout, so the kinds are the descriptions with every number replaced by ``#``; each
kind is counted per input set over all training seeds, with one example as it was
written. A reader can then see whether force changed *how* a policy fails (it regrasps,
it turns the handle further) even where the success rates do not differ.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import TypedDict

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")

#: The kind of a failed rollout that says nothing of how (a fault, a time-out alone).
UNDESCRIBED = "(no description)"

FAILURE_MODES_NAME = "failure_modes.md"


class FailureKind(TypedDict):
    kind: str
    count: int
    example: str


def failure_kind(description: str | None) -> str:
    """A description with its numbers replaced by ``#`` (so that rollouts group)."""
    if not description:
        return UNDESCRIBED
    return _NUMBER.sub("#", description.strip())


def tabulate(rollouts: Iterable[Mapping[str, object]]) -> tuple[int, list[FailureKind]]:
    """(failures, kinds most frequent first) over ``rollouts`` (an evaluation's)."""
    counts: Counter[str] = Counter()
    examples: dict[str, str] = {}
    for rollout in rollouts:
        if rollout.get("success"):
            continue
        text = rollout.get("failure")
        if not text and rollout.get("fault"):
            text = f"fault: {rollout['fault']}"
        kind = failure_kind(str(text) if text else None)
        counts[kind] += 1
        examples.setdefault(kind, str(text or UNDESCRIBED))
    kinds = [
        FailureKind(kind=k, count=n, example=examples[k])
        for k, n in sorted(counts.items(), key=lambda item: (-item[1], item[0]))
    ]
    return sum(counts.values()), kinds


def failure_modes_markdown(
    evaluations: Mapping[str, Mapping[str, Sequence[Mapping[str, object]]]],
) -> str:
    """``evaluations``: task -> input set -> the rollouts of all its training seeds."""
    lines = [
        "# How the rollouts failed",
        "",
        "Per task and input set, over every training seed's report rollouts: each kind of "
        "failure is the task's own description with its numbers replaced by #, counted, "
        "with one example as written (learning/failure_modes.py).",
    ]
    for task, by_inputs in evaluations.items():
        lines += ["", f"## {task}", ""]
        lines += ["| inputs | failed | kind | count | example |", "|---|---|---|---|---|"]
        for inputs, rollouts in by_inputs.items():
            failed, kinds = tabulate(rollouts)
            total = len(rollouts)
            if not kinds:
                lines.append(f"| {inputs} | 0 of {total} | — | — | — |")
                continue
            for i, entry in enumerate(kinds):
                head = f"| {inputs} | {failed} of {total} " if i == 0 else "| | "
                kind, example = _cell(entry["kind"]), _cell(entry["example"])
                lines.append(f"{head}| {kind} | {entry['count']} | {example} |")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """Text that cannot break a Markdown table row."""
    return text.replace("|", "/").replace("\n", " ")
