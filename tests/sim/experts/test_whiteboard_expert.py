"""Whiteboard Erasing's expert: it wipes the mark off, notices a pass that did not press
by the force it felt, and wipes again; while the eraser is on the mark, neither camera
sees whether the ink is going."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gelloforce.sim.camera_coverage import pixel_counts
from gelloforce.sim.experts import EXPERTS, ExpertConfig, make_expert
from gelloforce.sim.experts.runner import run_episode
from gelloforce.sim.experts.whiteboard_erasing import GOOD_PRESS_N, WhiteboardErasingExpert

TASK = "whiteboard_erasing"
INK = {"ink": ("whiteboard_erasing/ink",)}
CAMS = ("scene", "wrist")


def _expert(miss: float) -> WhiteboardErasingExpert:
    return WhiteboardErasingExpert(ExpertConfig(miss_probability=miss, max_duration_s=60.0))


def test_registered() -> None:
    assert EXPERTS[TASK] is WhiteboardErasingExpert
    assert make_expert(TASK).task_name == TASK


@pytest.mark.timeout(600)
def test_erases_the_mark_on_ten_seeds(rigs) -> None:
    rig = rigs(TASK)
    expert = make_expert(TASK)
    outcomes = [run_episode(rig, expert, seed) for seed in range(10, 20)]
    rate = sum(o.success for o in outcomes) / len(outcomes)
    assert rate >= 0.95, [(o.seed, o.success, o.metrics, o.fault) for o in outcomes]
    assert all(o.recoveries == 0 for o in outcomes)
    # Not just "more than half": a clean pass takes the whole mark off.
    assert min(o.metrics["erased_fraction"] for o in outcomes) > 0.9


@pytest.mark.timeout(600)
def test_planted_misses_are_felt_and_followed_by_a_second_pass(rigs) -> None:
    """The planted pass skims the board: no ink goes, the force estimate stays near
    zero, and the expert wipes again (it never looks at the ink to decide)."""
    rig = rigs(TASK)
    for seed in (1, 5, 11, 16):
        expert = _expert(miss=1.0)
        erased_at_rewipe: list[float] = []

        def watch(sample: Any, action: Any, expert=expert, seen=erased_at_rewipe) -> None:
            if action.phase == "rewipe" and not seen:
                seen.append(rig.task.erased_fraction())

        outcome = run_episode(rig, expert, seed, on_tick=watch)
        assert outcome.success and not outcome.gave_up, outcome
        assert expert.log.planted_miss and outcome.recoveries == 1
        assert erased_at_rewipe == [0.0]  # the skimming pass wiped nothing off
        names = [name for _t, name in outcome.phases]
        first_wipe = names.index("wipe")
        assert names[first_wipe + 1 : first_wipe + 3] == ["lift", "rewipe"]
        assert names.count("wipe") == 2 and names[-1] == "done"
        skim, pressed = (np.asarray(f) for f in expert.pass_forces)
        assert np.mean(np.abs(skim)) < 1.5  # felt nothing: the estimate's noise only
        assert np.mean(pressed >= GOOD_PRESS_N) >= 0.8
        assert outcome.metrics["erased_fraction"] > 0.9


class _Enough(Exception):
    """Ends an episode from ``on_tick`` once the measurement is taken."""


@pytest.mark.timeout(300)
def test_the_mark_is_hidden_under_the_eraser_from_both_cameras(rigs) -> None:
    """The paper's failure mode, here on its own: in mid-pass, with all the ink still on
    the board (the planted pass skims it), the scene and the wrist cameras each see at
    most a tenth of the mark they saw at the start. Only the force says it is not going."""
    import mujoco

    rig = rigs(TASK)
    model, data = rig.follower.model, rig.follower.data
    expert = _expert(miss=1.0)
    start: dict[str, int] = {}
    hidden: list[tuple[float, float, float]] = []
    renderer = mujoco.Renderer(model, height=48, width=64)

    def ink_seen() -> dict[str, int]:
        return {cam: pixel_counts(model, data, cam, 48, 64, INK, renderer)["ink"] for cam in CAMS}

    def look(sample: Any, action: Any) -> None:
        if not start:
            start.update(ink_seen())
        if action.phase == "wipe" and len(expert.press_log) % 10 == 0:
            seen = ink_seen()
            assert rig.task.erased_fraction() == 0.0
            force = expert.press_n(sample, rig)
            hidden.append((seen["scene"] / start["scene"], seen["wrist"] / start["wrist"], force))
        if action.phase == "lift":
            raise _Enough

    try:
        with pytest.raises(_Enough):
            run_episode(rig, expert, 4, on_tick=look)
    finally:
        renderer.close()
    assert min(start.values()) >= 5, start  # both see the mark before the wipe
    both = [(s, w, f) for s, w, f in hidden if max(s, w) <= 0.1]
    assert len(both) >= 3, hidden  # several moments when neither camera sees it
    assert all(abs(f) < 2.0 for _s, _w, f in both), both


@pytest.mark.timeout(300)
def test_operator_like_variation_still_erases(rigs) -> None:
    rig = rigs(TASK)
    expert = make_expert(TASK, vary=True)
    outcomes = [run_episode(rig, expert, seed) for seed in (2, 3)]
    assert all(o.success for o in outcomes), outcomes


class _StandStill:
    """An operator that keeps GELLO at home and is done at once (a policy that froze)."""

    max_duration_s = 2.0

    def reset(self, rig: Any, seed: int) -> None:
        self.q = rig.hand_target()

    def act(self, sample: Any, rig: Any) -> Any:
        from gelloforce.sim.episode_runner import OperatorAction

        return OperatorAction(q_hand_rad=self.q, gripper=0.0, done=True, phase="policy")


def test_a_failed_rollout_says_why(rigs) -> None:
    from gelloforce.sim.demonstrations import make_loop
    from gelloforce.sim.episode_runner import run_episode as run_rollout

    rig = rigs(TASK)
    result = run_rollout(rig, make_loop(rig), _StandStill(), seed=3, linger_s=0.2)
    assert not result.success
    assert result.failure is not None
    assert result.failure.startswith("erased 0 % of the mark; the eraser never touched")
