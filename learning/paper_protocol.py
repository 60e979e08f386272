"""``gelloforce experiment --paper-protocol``: the paper's Table I settings, and what differs.

The paper trains ACT on 25 demonstrations per task (22 for training, 3 for validation:
:data:`learning.split.VAL_FRACTION`), three training seeds, 15 rollouts per policy,
with ACT's network (chunk 50), temporal ensembling (m = 0.01) and the policy's joint
targets replacing the leader. The flag sets each of those and says which given value it
replaced; :func:`remaining_differences` names what no flag can make the same here, so a
reader of the table knows what "paper protocol" does and does not mean.
"""

from __future__ import annotations

from gelloforce.sim.task_names import TABLE_I_TASKS

#: Experiment option -> the paper's value (option names as ``gelloforce experiment`` has them).
PAPER_SETTINGS: dict[str, object] = {
    # Table I's four columns, all simulated here (docs/tasks.md); also the default.
    "tasks": ",".join(TABLE_I_TASKS),
    "episodes": 25,
    "seeds": 3,
    "rollouts": 15,
    "preset": "paper",
    "execution": "temporal_ensembling",
    "ensemble_decay": 0.01,
    "rollout_mode": "leader",
}


def apply_paper_settings(options: object) -> list[str]:
    """Set every :data:`PAPER_SETTINGS` attribute on ``options`` (an argparse namespace);
    returns ``"name: given -> paper"`` for each value it changed."""
    changed = []
    for name, value in PAPER_SETTINGS.items():
        given = getattr(options, name)
        if given != value:
            changed.append(f"{name}: {given} -> {value}")
            setattr(options, name, value)
    return changed


def remaining_differences(imagenet_weights_found: bool) -> list[str]:
    """What still differs from the paper's experiment under the paper's settings."""
    differences = [
        "simulated tasks, scenes and cameras (MuJoCo), not the real rig and its cameras",
        "demonstrations by a scripted expert through the virtual GELLO, not by people",
        "training on this machine's CPU for the preset's steps, not on a GPU",
    ]
    if not imagenet_weights_found:
        differences.insert(
            0,
            "no ImageNet ResNet18 weights on this machine (nothing is downloaded): the "
            "backbone trains from scratch with GroupNorm",
        )
    return differences
