"""Both scripted experts, end to end through the virtual GELLO, the FP loop and the follower.

Fast tests run one deliberately missed first grasp per task (recovery, success, and the
expert never writing the simulation) and one normal episode (variation between seeds).
The slow test measures the success rate over 10 seeds per task.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.sim.experts import EXPERTS, ExpertConfig, UnknownExpertError, make_expert
from gelloforce.sim.experts.runner import make_loop, run_episode

TASKS = sorted(EXPERTS)
#: The phase that follows a noticed miss, where it is not a new grasp: the eraser stays
#: in the gripper, and a pass that did not press is wiped again.
RECOVERY_PHASE = {"whiteboard_erasing": "rewipe"}


def _state(rig) -> dict[str, np.ndarray]:
    d = rig.follower.data
    return {
        "qpos": d.qpos.copy(),
        "qvel": d.qvel.copy(),
        "ctrl": d.ctrl.copy(),
        "mocap_pos": d.mocap_pos.copy(),
        "mocap_quat": d.mocap_quat.copy(),
        "hand": rig.gello.hand.target_axes_rad,
        "leader_q": rig.gello.physics.q_rad.copy(),
    }


def test_registry_and_unknown_names() -> None:
    assert set(TASKS) == {"nut_assembly", "door_opening", "drawer_opening", "whiteboard_erasing"}
    for task in TASKS:
        assert make_expert(task).task_name == task
    with pytest.raises(UnknownExpertError, match="drawer_opening, nut_assembly, whiteboard"):
        make_expert("peg_in_hole")


@pytest.mark.timeout(240)
@pytest.mark.parametrize("task", TASKS)
def test_missed_grasp_is_recovered_without_touching_the_simulation(rigs, task: str) -> None:
    """First grasp misses on purpose; the expert notices, retries and succeeds. Each
    ``act`` leaves MuJoCo, GELLO and the hand exactly as they were: it only returns a
    target, which this loop (as the recorder does) hands to ``rig.set_hand_target``."""
    rig = rigs(task)
    expert = EXPERTS[task]()
    expert.config = ExpertConfig(miss_probability=1.0, max_duration_s=expert.max_duration_s)
    seed = 5
    rig.reset(seed)
    loop = make_loop(rig)
    expert.reset(rig, seed)
    for _ in range(loop.config.bias_calibration_ticks):
        loop.tick()
        loop.clock.wait()
    loop.engage()
    phases = []
    action = None
    for _ in range(int(expert.max_duration_s * 50)):
        sample = loop.tick()
        loop.clock.wait()
        before = _state(rig)
        action = expert.act(sample, rig)
        after = _state(rig)
        for key, value in before.items():
            np.testing.assert_array_equal(after[key], value, err_msg=f"act() changed {key}")
        rig.set_hand_target(action.q_hand_rad, action.gripper)
        phases.append(action.phase)
        assert sample.fault is None, sample.fault
        if action.done:
            break
    assert action is not None and action.done and action.phase == "done"
    assert expert.log.recoveries >= 1 and RECOVERY_PHASE.get(task, "regrasp") in phases
    assert rig.task.success(rig.follower.model, rig.follower.data, gripper_open=True)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("task", TASKS)
def test_episodes_succeed_and_differ_between_seeds(rigs, task: str) -> None:
    rig = rigs(task)
    expert = make_expert(task)
    traces: list[np.ndarray] = []
    outcomes = []
    for seed in (1, 2):
        hand: list[np.ndarray] = []

        def record(sample, action, hand=hand) -> None:
            hand.append(action.q_hand_rad)

        outcomes.append(run_episode(rig, expert, seed, on_tick=record))
        traces.append(np.asarray(hand))
    for outcome in outcomes:
        assert outcome.success, outcome
        assert not outcome.timed_out and not outcome.gave_up
        assert outcome.duration_s < expert.max_duration_s
    # Natural variation: different layouts, speeds and pauses give different hand paths
    # and different phase timings.
    assert outcomes[0].phases != outcomes[1].phases
    n = min(len(t) for t in traces)
    assert np.max(np.abs(traces[0][:n] - traces[1][:n])) > 0.05


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("task", TASKS)
def test_success_rate_over_ten_seeds_is_at_least_90_percent(rigs, task: str) -> None:
    rig = rigs(task)
    expert = make_expert(task)
    outcomes = [run_episode(rig, expert, seed) for seed in range(10, 20)]
    rate = sum(o.success for o in outcomes) / len(outcomes)
    assert rate >= 0.9, [(o.seed, o.success, o.metrics) for o in outcomes]
