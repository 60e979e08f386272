"""Which demonstrations plant a missed grasp must not be readable from the scene.

The expert once drew from the scene's own random stream (``default_rng(seed)``), so
its first draw, "plant a miss?", was the scene's first coordinate: every planted miss
fell where the object stood in the nearest fifth of its x range (all 34 of 200 per task
in results/table1_cpu_v5), and a position-only policy could learn where to miss from
the cameras. Here, for every task, the planted seeds' object x (the task's own
``env_state``, after a real reset) is spread like everyone's."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.sim.experts import ExpertConfig, make_expert
from gelloforce.sim.task_names import TABLE_I_TASKS

SEEDS = range(200)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("task", TABLE_I_TASKS)
def test_planted_misses_fall_anywhere_in_the_scene(rigs, task: str) -> None:
    rig = rigs(task)
    expert = make_expert(task, miss_probability=0.2)
    assert isinstance(expert.config, ExpertConfig) and not expert.config.vary
    xs, planted = [], []
    for seed in SEEDS:
        rig.reset(seed)
        expert.reset(rig, seed)
        xs.append(float(rig.task.env_state(rig.follower.model, rig.follower.data)[0]))
        planted.append(expert.log.planted_miss)
    xs_arr, planted_arr = np.array(xs), np.array(planted)
    assert 20 <= planted_arr.sum() <= 60  # about a fifth of 200
    ranks = xs_arr.argsort().argsort() / (len(xs_arr) - 1)  # 0 nearest, 1 farthest
    # Independent: the planted seeds' mean rank is near 0.5 (sd ~0.05); drawn from the
    # scene's stream it was under 0.1, none above the lowest fifth.
    assert 0.3 < ranks[planted_arr].mean() < 0.7, ranks[planted_arr]
    assert (ranks[planted_arr] > 0.5).sum() >= 5
