"""The demonstrations a policy can learn from: deterministic, unimodal, DART-labelled.

Why each property matters is in docs/learning.md ("The recipe"); in short, randomness a
policy cannot observe is label noise, several arm configurations for one scene are
averaged into none, and DART shows the policy how the expert corrects a drift.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.episode import list_episodes, load_episode
from gelloforce.sim.dart import DartConfig, DartOperator
from gelloforce.sim.demonstrations import make_loop
from gelloforce.sim.episode_runner import run_episode as run_shared_episode
from gelloforce.sim.experts import ExpertConfig, make_expert


def test_experts_are_deterministic_by_default() -> None:
    config = ExpertConfig()
    assert not config.vary and config.miss_probability == 0.0
    assert ExpertConfig.human_like().vary and ExpertConfig.human_like().miss_probability > 0


PLAN_PARAMETERS = {
    "nut_assembly": (
        "speed_factor",
        "pregrasp_height_m",
        "lift_height_m",
        "hover_clearance_m",
        "drop_height_m",
        "retreat_height_m",
        "plan_miss",
    ),
    "drawer_opening": ("speed_factor", "pregrasp_height_m", "pull_time_s", "plan_miss"),
    "whiteboard_erasing": ("speed_factor", "wipe_speed_mps", "plan_miss"),
    "door_opening": (
        "speed_factor",
        "standoff_m",
        "insert_depth_m",
        "turn_margin_rad",
        "open_goal_rad",
        "turn_time_s",
        "pull_time_s",
        "plan_miss",
        "tilt_rad",
        "closing_sign",
    ),
}


@pytest.mark.parametrize("task", sorted(PLAN_PARAMETERS))
def test_plan_depends_on_the_scene_only(rigs, task: str) -> None:
    """Deterministic experts draw nothing: every plan parameter is the same for every
    seed (only the objects' poses differ), and the start waits the same time. The
    operator-like expert draws them per episode."""

    def plans(vary: bool) -> list[dict]:
        rig = rigs(task)
        out = []
        for seed in (0, 1, 2):
            rig.reset(seed)
            expert = make_expert(task, seed, vary=vary)
            expert.reset(rig, seed)
            out.append({name: getattr(expert, name) for name in PLAN_PARAMETERS[task]})
        return out

    fixed = plans(vary=False)
    assert fixed[0] == fixed[1] == fixed[2]
    assert not fixed[0]["plan_miss"]
    varied = plans(vary=True)
    assert varied[0]["speed_factor"] != varied[1]["speed_factor"]


@pytest.mark.timeout(240)
def test_door_pregrasp_is_one_arm_configuration_across_seeds(rigs) -> None:
    """Every seed's pre-grasp posture lies within 0.5 rad of the per-joint median (the
    first expert spread q1 over -1.6..+1.7 rad with four branches)."""
    rig = rigs("door_opening")
    postures = []
    for seed in range(25):
        rig.reset(seed)
        expert = make_expert("door_opening", seed)
        expert.reset(rig, seed)
        postures.append(expert.q_pregrasp)
    postures = np.asarray(postures)
    spread = np.abs(postures - np.median(postures, axis=0)).max(axis=0)
    assert np.all(spread < 0.5), np.round(spread, 2)


def test_varied_door_expert_still_searches_branches(rigs) -> None:
    rig = rigs("door_opening")
    rig.reset(2)
    expert = make_expert("door_opening", 2, vary=True)
    expert.reset(rig, 2)
    assert expert.config.vary and np.isfinite(expert.branch_score)


def test_dart_noise_is_slow_bounded_and_only_in_free_space_phases() -> None:
    class Still:
        max_duration_s = 1.0

        def __init__(self) -> None:
            self.phase = "reach"

        def reset(self, rig, seed) -> None:
            pass

        def act(self, sample, rig):
            from gelloforce.sim.experts.base import ExpertAction

            return ExpertAction(np.zeros(7), 0.0, False, self.phase)

    still = Still()
    op = DartOperator(still, "nut_assembly", DartConfig(fraction=1.0, sigma_rad=0.03))
    op.reset(None, 0)
    offsets = []
    for _ in range(500):
        offsets.append(op.act(None, None).q_hand_rad)
    offsets = np.asarray(offsets)
    assert 0.01 < offsets[100:].std() < 0.06
    # Slow: a tick's change is a small part of the spread (white noise would be 1.4x).
    assert np.diff(offsets[100:], axis=0).std() < 0.4 * offsets[100:].std()
    still.phase = "close"
    for _ in range(50):
        last = op.act(None, None).q_hand_rad
    np.testing.assert_array_equal(last, np.zeros(7))  # faded out: grasps run clean


@pytest.mark.timeout(240)
def test_dart_labels_are_the_clean_expert_targets(rigs, tmp_path) -> None:
    """Noise moves the executed hand target; the stored action is the loop's target
    minus exactly the offset in force, so the label is what the expert meant."""
    rig = rigs("nut_assembly")
    loop = make_loop(rig)
    op = DartOperator(make_expert("nut_assembly"), "nut_assembly", DartConfig(fraction=1.0))
    recorder = EpisodeRecorder(50.0, RecordingConfig(), label_offset=op.label_offset)
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    loop.listeners.append(recorder.on_sample)
    loop.listeners.append(lambda s: seen.append((s.q_target.copy(), op.label_offset())))
    try:
        result = run_shared_episode(rig, loop, op, 4, recorder, tmp_path, {"task": "nut"})
    finally:
        loop.listeners.clear()
    assert result.success, result
    episode = load_episode(list_episodes(tmp_path)[0], load_images=False)
    engaged = seen[-episode.num_steps :]
    targets = np.asarray([t for t, _ in engaged])
    offsets = np.asarray([o for _, o in engaged])
    assert np.abs(offsets).max() > 0.02  # the episode really was perturbed
    np.testing.assert_allclose(episode.action[:, :7], targets - offsets, atol=1e-5)
    # Executed (leader) and label differ by the noise while it is on.
    gap = np.abs(episode.qpos[:, :7] - episode.action[:, :7]).max(axis=1)
    assert gap[np.abs(offsets).max(axis=1) > 0.03].mean() > 0.02


@pytest.mark.timeout(280)
def test_recording_uses_several_processes_and_names_episodes_by_seed(tmp_path) -> None:
    from gelloforce.sim.demonstration_settings import DemonstrationSettings
    from gelloforce.sim.demonstrations import record_demonstrations

    settings = DemonstrationSettings(task="door_opening", episodes=2, seed_start=7)
    summary = record_demonstrations(settings, tmp_path, progress=False, workers=2)
    assert summary["successes"] == 2, summary
    names = sorted(p.name for p in list_episodes(tmp_path))
    assert names == ["episode_7.hdf5", "episode_8.hdf5"]
    episode = load_episode(tmp_path / "episode_8.hdf5", load_images=False)
    assert episode.metadata["seed"] == 8 and not episode.metadata["expert_variation"]
    assert episode.env_state is not None and episode.env_state.shape[1] == 7
    # Re-running finds both and records nothing.
    again = record_demonstrations(settings, tmp_path, progress=False, workers=2)
    assert again["new_episodes"] == [] and again["successes"] == 2


def test_misses_are_planted_without_the_rest_of_the_variation() -> None:
    """``miss_probability`` alone plants missed first grasps in deterministic experts
    (the recoveries force inputs can learn from); ``None`` keeps the expert's own."""
    planted = make_expert("drawer_opening", miss_probability=0.3).config
    assert planted.miss_probability == 0.3 and not planted.vary
    assert planted.max_duration_s == make_expert("drawer_opening").config.max_duration_s
    assert make_expert("nut_assembly", vary=True).config.miss_probability == 0.15
    assert make_expert("nut_assembly", vary=True, miss_probability=0.0).config.vary
    with pytest.raises(ValueError, match="miss_fraction"):
        from gelloforce.sim.demonstration_settings import DemonstrationSettings

        DemonstrationSettings(task="drawer_opening", miss_fraction=1.5)


@pytest.mark.timeout(280)
def test_a_recorded_planted_miss_is_labelled_in_the_episode(tmp_path) -> None:
    from gelloforce.sim.demonstration_settings import DemonstrationSettings
    from gelloforce.sim.demonstrations import record_demonstrations

    settings = DemonstrationSettings(task="drawer_opening", episodes=1, miss_fraction=1.0)
    summary = record_demonstrations(settings, tmp_path, progress=False)
    assert summary["successes"] == 1, summary
    meta = load_episode(list_episodes(tmp_path)[0], load_images=False).metadata
    assert meta["miss_fraction"] == 1.0 and not meta["expert_variation"]
    assert meta["expert"]["planted_miss"] and meta["expert"]["recoveries"] >= 1
