"""Which of a training run's policies is meant: the default, the forms a name takes,
and the one an experiment reported for its leg.

One module for what was decided in four places (``gelloforce eval``'s default, the web
app's eval job, ``ACTPolicy.load`` and an experiment without selection rollouts), and
for the selection rule itself, so ``eval --policy selected`` reproduces an experiment's
choice with the code that made it. Free of torch: the experiment's configuration and
the web forms import it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

#: The policy deployed and evaluated unless told otherwise: the weights after the last
#: step. ``best`` ranks by a validation loss that feeds the CVAE the true future's
#: latent, which does not rank closed-loop behaviour (docs/learning.md, "policy choice").
DEFAULT_POLICY = "last"
#: The policy an experiment reported for the leg a run belongs to (:func:`reported_policy`).
SELECTED = "selected"
#: The forms a policy name takes, for help texts and errors.
POLICY_FORMS = "best, last, step<N> or selected"
#: The same, as a pattern (the web app's eval job).
POLICY_PATTERN = r"^(best|last|selected|step[0-9]+)$"


def is_policy_name(text: str) -> bool:
    """``best``, ``last``, ``selected`` or ``step<N>`` (a snapshot kept during training):
    :data:`POLICY_PATTERN`, the one statement of the forms the CLI and the form accept."""
    return re.fullmatch(POLICY_PATTERN, text) is not None


def most_successful(successes: Mapping[str, int], candidates: Sequence[str]) -> str:
    """The selection rule: the candidate with most successes on the selection seeds;
    a tie goes to the later one (trained longer, the learning rate lower)."""
    return max(candidates, key=lambda which: (successes[which], candidates.index(which)))


SNAPSHOT_DIR = "snapshots"  # policy_step<N>.pt every TrainConfig.snapshot_every_steps


def snapshot_name(step: int) -> str:
    return f"policy_step{step}.pt"


def snapshot_steps(run_dir: Path) -> list[int]:
    """Steps of the policy snapshots a run kept, ascending."""
    steps = []
    for path in (Path(run_dir) / SNAPSHOT_DIR).glob("policy_step*.pt"):
        digits = path.stem.removeprefix("policy_step")
        if digits.isdigit():
            steps.append(int(digits))
    return sorted(steps)


def snapshot_candidates(run_dir: Path) -> list[str]:
    """What selection rolls out: the run's snapshots in step order, or its last policy
    when it kept none."""
    return [f"step{step}" for step in snapshot_steps(run_dir)] or ["last"]


def reported_policy(run_dir: str | Path) -> str:
    """The policy the experiment holding ``run_dir`` (``<experiment>/runs/<task>/<input
    set>/seed<N>``) reported for that leg: its selection rollouts' choice by
    :func:`most_successful`, or the experiment's ``policy`` where it chose none.

    Raises:
        ValueError: ``run_dir`` is not an experiment's leg, or its selection is not done.
    """
    from gelloforce.learning.experiment import CONFIG_NAME

    run = Path(run_dir).resolve()
    experiment = run.parents[3] if len(run.parents) > 3 else None
    if (
        experiment is None
        or run.parents[2].name != "runs"
        or not (experiment / CONFIG_NAME).is_file()
    ):
        raise ValueError(
            f"{run_dir} is not a leg of an experiment (<experiment>/runs/<task>/<inputs>/"
            f"seed<N> beside {CONFIG_NAME}): name the policy (best, last or step<N>)"
        )
    config = json.loads((experiment / CONFIG_NAME).read_text())
    if not config.get("select_rollouts"):
        return str(config.get("policy", DEFAULT_POLICY))
    leg = "__".join(run.parts[-3:])
    record = experiment / "selection" / f"{leg}.json"
    candidates = snapshot_candidates(run)
    done = json.loads(record.read_text()) if record.is_file() else {}
    missing = [which for which in candidates if which not in done]
    if missing:
        raise ValueError(
            f"{run_dir}: the experiment has not chosen this leg's policy yet ({record.name} "
            f"has {len(candidates) - len(missing)} of {len(candidates)} candidates; "
            f"missing {', '.join(missing)}); resume the experiment or name a policy"
        )
    return most_successful(done, candidates)
