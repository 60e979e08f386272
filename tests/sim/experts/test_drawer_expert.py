"""Drawer Opening's expert: it opens the drawer, notices a missed grasp by the drawer not
following, grasps again; a missed and a good grasp look alike but feel different."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gelloforce.control.follower.estimate_noise import EstimateNoise
from gelloforce.sim.experts import EXPERTS, ExpertConfig, make_expert
from gelloforce.sim.experts.drawer_opening import DrawerOpeningExpert
from gelloforce.sim.experts.runner import run_episode

TASK = "drawer_opening"


def _expert(miss: float) -> DrawerOpeningExpert:
    return DrawerOpeningExpert(ExpertConfig(miss_probability=miss, max_duration_s=40.0))


def test_registered() -> None:
    assert EXPERTS[TASK] is DrawerOpeningExpert
    assert make_expert(TASK).task_name == TASK


@pytest.mark.timeout(300)
def test_opens_the_drawer_on_ten_seeds(rigs) -> None:
    rig = rigs(TASK)
    expert = make_expert(TASK)
    outcomes = [run_episode(rig, expert, seed) for seed in range(10, 20)]
    rate = sum(o.success for o in outcomes) / len(outcomes)
    assert rate >= 0.95, [(o.seed, o.success, o.metrics, o.fault) for o in outcomes]
    assert all(o.recoveries == 0 and not expert.log.planted_miss for o in outcomes)


@pytest.mark.timeout(300)
def test_planted_misses_are_followed_by_a_regrasp_and_success(rigs) -> None:
    rig = rigs(TASK)
    for seed in (1, 5, 11, 16):
        expert = _expert(miss=1.0)
        outcome = run_episode(rig, expert, seed)
        assert outcome.success and not outcome.gave_up, outcome
        assert expert.log.planted_miss and outcome.recoveries == 1
        names = [name for _t, name in outcome.phases]
        first_pull = names.index("pull")
        assert names[first_pull + 1] == "regrasp"  # judged a miss on the first pull
        assert names[first_pull + 2 :].count("pull") == 1 and names[-1] == "done"


@pytest.mark.timeout(300)
def test_operator_like_variation_still_opens_the_drawer(rigs) -> None:
    rig = rigs(TASK)
    expert = make_expert(TASK, vary=True)
    outcomes = [run_episode(rig, expert, seed) for seed in (2, 3, 4)]
    assert all(o.success for o in outcomes), outcomes


def _first_pull(rig: Any, miss: float, seed: int) -> dict[str, Any]:
    """Scene image 0.5 s into the first pull, and tau_ext over close + first pull."""
    expert = _expert(miss)
    seen: dict[str, Any] = {"close": [], "pull": []}

    def record(sample: Any, action: Any) -> None:
        if expert.attempts > 0 or action.phase not in seen:
            return
        seen[action.phase].append(np.asarray(sample.tau_ext, dtype=float).copy())
        if action.phase == "pull" and len(seen["pull"]) == 25:
            seen["image"] = rig.render("scene", 64, 48).astype(float)

    assert run_episode(rig, expert, seed, on_tick=record).success
    return seen


@pytest.mark.timeout(300)
def test_a_missed_grasp_looks_like_a_good_one_but_feels_different(rigs) -> None:
    """At the policy's 48x64, the scene camera shows a missed grasp about as a good one
    (less than the change between two chest placements); the joint torques differ by
    several Nm once the hand pulls, far above the estimate's 0.1-0.5 Nm noise."""
    rig = rigs(TASK)
    good, missed, elsewhere = (_first_pull(rig, m, s) for m, s in ((0.0, 4), (1.0, 4), (0.0, 7)))
    look_alike = float(np.abs(good["image"] - missed["image"]).mean())
    placement = float(np.abs(good["image"] - elsewhere["image"]).mean())
    assert look_alike < 0.5 * placement, (look_alike, placement)

    # The same tick of the first pull (0.7-1.0 s in, before the miss is judged): the
    # held handle drags the slide's friction, the empty hand only itself.
    held = np.mean(good["pull"][35:50], axis=0)
    empty = np.mean(missed["pull"][35:50], axis=0)
    assert np.max(np.abs(held - empty)) > 2.0, (held, empty)
    noise = EstimateNoise()
    spread = np.asarray(noise.white_std_nm) + np.asarray(noise.bias_std_nm)
    assert np.max(np.abs(held - empty) / spread) > 5.0, (held, empty, spread)


def test_the_expert_log_is_summarised_for_the_episode_metadata() -> None:
    from gelloforce.sim.episode_runner import _expert_log_metadata
    from gelloforce.sim.experts import ExpertLog

    log = ExpertLog(recoveries=1, planted_miss=True)
    expert = _expert(miss=1.0)
    expert.log = log
    assert _expert_log_metadata(expert) == {
        "planted_miss": True,
        "recoveries": 1,
        "gave_up": False,
    }
    assert _expert_log_metadata(object()) is None  # a policy has no log
