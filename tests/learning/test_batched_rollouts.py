"""Several simulated rollouts side by side, their policy queries batched (issue 27).

The policy is the ``cpu`` preset's network with random weights and statistics that put
its targets within a hundredth of a radian of the arm's start: it engages, moves a
little and never succeeds, so every rollout runs its whole time limit and two runs of
the same seed can be compared tick by tick. What a batch must not change: each rollout
ensembles only its own chunks, sees only its own scene, ends where it would alone, and
its results come back in seed order.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gelloforce.learning import checkpoint as ckpt
from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel
from gelloforce.learning.act.normalization import MIN_STD, NormStats
from gelloforce.learning.evaluate import (
    LEGACY_OFFSAMPLES,
    evaluate,
    trained_rate_hz,
    training_offsamples,
)
from gelloforce.learning.observation import Observation
from gelloforce.learning.policy import ACTPolicy, PolicySlot
from gelloforce.learning.sim_rollout import (
    LeaderRollout,
    leader_place_loop,
    run_leader_rollout,
    run_leader_rollouts,
)
from gelloforce.sim.panda_scene import OFFSCREEN_SAMPLES
from gelloforce.sim.rig import SimRigConfig, build_sim_rig

CAMERAS = {"scene": (48, 64), "wrist": (48, 64)}
TASK = "nut_assembly"
SEEDS = [2000, 2001, 2002]
SECONDS = 0.6
RATE_HZ = 50.0  # the rate the policy's (untrained) chunks are read at


def _start_pose() -> np.ndarray:
    rig = build_sim_rig(SimRigConfig(task=TASK, seed=SEEDS[0]))
    try:
        rig.reset(SEEDS[0])
        state = rig.follower.state()
        return np.append(state.q_rad, state.gripper)
    finally:
        rig.close()


@pytest.fixture(scope="module")
def policy_parts():
    torch.manual_seed(0)
    config = preset("cpu").model.replace(
        inputs="position+force", camera_names=tuple(sorted(CAMERAS)), pretrained_backbone_path=None
    )
    start = _start_pose()
    stats = NormStats(
        {"qpos": start, "effort": np.zeros(config.effort_dim), "action": start},
        {
            "qpos": np.ones(config.state_dim),
            "effort": np.ones(config.effort_dim),
            "action": np.full(config.state_dim, MIN_STD),
        },
    )
    return ACTModel(config), stats


@pytest.fixture
def rigs():
    made = [build_sim_rig(SimRigConfig(task=TASK, seed=SEEDS[0])) for _ in range(2)]
    yield made
    for rig in made:
        rig.close()


def _traces(on: dict[int, list[np.ndarray]], seed: int):
    def on_tick(_sample, target):
        on.setdefault(seed, []).append(np.asarray(target, dtype=float).copy())

    return on_tick


def test_a_batched_query_equals_single_queries(policy_parts, rigs):
    model, stats = policy_parts
    policy = ACTPolicy(model, stats)
    observations = []
    for rig, seed in zip(rigs, SEEDS, strict=False):
        rig.reset(seed)
        fs = rig.follower.state()
        images = {name: rig.render(name, hw[1], hw[0]) for name, hw in CAMERAS.items()}
        observations.append(Observation(np.append(fs.q_rad, fs.gripper), images, fs.tau_ext_nm))
    batched = policy.predict_chunks(observations)
    assert len(batched) == len(observations)
    for obs, chunk in zip(observations, batched, strict=True):
        single = policy.predict_chunk(obs.qpos, obs.images, obs.effort)
        assert chunk.shape == single.shape == (model.config.chunk_size, 8)
        np.testing.assert_allclose(chunk, single, rtol=0, atol=1e-6)
    # Different scenes give different chunks: each row is its own observation's.
    assert not np.allclose(batched[0], batched[1], atol=1e-9)


def test_side_by_side_rollouts_are_the_rollouts_each_would_be_alone(policy_parts, rigs):
    model, stats = policy_parts
    policy = ACTPolicy(model, stats)

    alone: dict[int, list[np.ndarray]] = {}
    loop = leader_place_loop(rigs[0], PolicySlot(policy), CAMERAS, rate_hz=RATE_HZ)
    expected = [
        run_leader_rollout(rigs[0], loop, seed, SECONDS, on_tick=_traces(alone, seed))
        for seed in SEEDS
    ]

    renders = [0]
    together: dict[int, list[np.ndarray]] = {}
    slots = []
    for rig in rigs:
        original = rig.render

        def counted(camera, width, height, _render=original):
            renders[0] += 1
            return _render(camera, width, height)

        slots.append(
            (rig, leader_place_loop(rig, PolicySlot(policy), {**CAMERAS}, rate_hz=RATE_HZ))
        )
        slots[-1][1].leader.render = counted
    started: list[int] = []

    def on_start(index, rollout):
        started.append(index)
        rollout.on_tick = _traces(together, rollout.seed)

    results = run_leader_rollouts(policy, slots, SEEDS, SECONDS, on_start=on_start)

    assert [r.seed for r in results] == SEEDS  # in seed order, whichever slot ran it
    assert sorted(started) == [0, 1, 2]
    for got, want in zip(results, expected, strict=True):
        assert want.fault is None and not want.success  # the holding policy's rollout
        assert (got.success, got.fault, got.steps, got.timed_out) == (
            want.success,
            want.fault,
            want.steps,
            want.timed_out,
        )
        assert got.steps == int(SECONDS * 50)
    for seed in SEEDS:
        assert len(together[seed]) == len(alone[seed])
        # The same targets tick by tick (the batch rounds differently: ~1e-7 rad).
        np.testing.assert_allclose(np.array(together[seed]), np.array(alone[seed]), atol=1e-4)
    # One render per camera per query, not a second one in the leader's read: each
    # engaged tick queries once (temporal ensembling), and each rollout's first target
    # is queried as it engages.
    queries = sum(len(t) for t in together.values()) + len(SEEDS)
    assert renders[0] == len(CAMERAS) * queries


def test_evaluate_with_a_batch_gives_the_outcomes_of_one_at_a_time(policy_parts, tmp_path):
    model, stats = policy_parts
    run = tmp_path / "run"
    run.mkdir()
    ckpt.save_atomic(
        {
            "model": model.state_dict(),
            "model_config": model.config.to_dict(),
            "norm_stats": stats.to_dict(),
            "step": 0,
            "val_loss": float("nan"),
            "precision": "fp32",
        },
        run / ckpt.LAST_POLICY_NAME,
    )
    (run / "config.json").write_text(json.dumps({"cameras": CAMERAS, "rate_hz": 50.0}))
    kwargs = dict(seed_offset=SEEDS[0], progress=False, max_duration_s=SECONDS, which="last")
    one = evaluate(run, TASK, 3, batch=1, **kwargs)
    (tmp_path / "progress").mkdir()
    three = evaluate(run, TASK, 3, batch=3, progress_dir=tmp_path / "progress", **kwargs)
    keys = ("seed", "success", "steps", "fault", "timed_out", "rollout_mode")
    assert [{k: r[k] for k in keys} for r in three.rollouts] == [
        {k: r[k] for k in keys} for r in one.rollouts
    ]
    records = [
        json.loads(line)
        for line in (tmp_path / "progress" / "progress.jsonl").read_text().splitlines()
    ]
    ends = [r for r in records if r["event"] == "rollout_end"]
    assert len(ends) == 3 and ends[-1]["step"] == ends[-1]["total_steps"] == 3 * int(SECONDS * 50)
    with pytest.raises(ValueError, match="leader"):
        evaluate(run, TASK, 2, batch=2, rollout_mode="operator_hand", **kwargs)

    # Demonstrations recorded at 25 Hz: the loop runs at 25 Hz, half the ticks in the
    # same time limit, in both rollout modes.
    (run / "config.json").write_text(json.dumps({"cameras": CAMERAS, "rate_hz": 25.0}))
    for mode in ("leader", "operator_hand"):
        (tmp_path / mode).mkdir()
        slow = evaluate(run, TASK, 1, rollout_mode=mode, progress_dir=tmp_path / mode, **kwargs)
        last = json.loads((tmp_path / mode / "progress.jsonl").read_text().splitlines()[-1])
        assert last["total_steps"] == int(SECONDS * 25), mode
        assert slow.rollouts[0]["sim_duration_s"] == pytest.approx(
            one.rollouts[0]["sim_duration_s"], abs=0.5
        ), mode


def test_the_rollout_rate_of_a_run_that_does_not_say_it(tmp_path):
    """Runs trained before config.json said the rate: their data's, else the loop's."""
    from gelloforce.episode.synthetic import write_synthetic_episode

    data = tmp_path / "data"
    write_synthetic_episode(data, 0, num_steps=5, cameras=("scene",), rate_hz=30.0)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": {"data_dir": str(data)}}))
    assert trained_rate_hz(run) == 30.0
    (run / "config.json").write_text(json.dumps({"train": {"data_dir": str(tmp_path / "x")}}))
    with pytest.warns(UserWarning, match="does not say the rate"):
        assert trained_rate_hz(run) == 50.0


def test_rollouts_render_as_the_training_data_was_rendered(tmp_path):
    from gelloforce.episode.synthetic import write_synthetic_dataset

    legacy = tmp_path / "legacy"
    write_synthetic_dataset(legacy, 1, num_steps=5, cameras=("scene",))
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": {"data_dir": str(legacy)}}))
    assert training_offsamples(run) == LEGACY_OFFSAMPLES  # recorded before the field
    (run / "config.json").write_text(json.dumps({"train": {"data_dir": str(tmp_path / "x")}}))
    assert training_offsamples(run) is None  # data not here: the scene's own setting
    rig = build_sim_rig(SimRigConfig(task=TASK, seed=0))
    try:
        assert rig.follower.model.vis.quality.offsamples == OFFSCREEN_SAMPLES
    finally:
        rig.close()


@pytest.mark.parametrize("calibration_ticks", [25, 10])
def test_a_rollout_holds_before_engaging_as_long_as_a_demonstration_did(
    policy_parts, rigs, calibration_ticks
):
    """The scene a policy starts from is settled as long as its demonstrations' was
    (sim.experts.runner engages after the loop's bias calibration): the hold before
    engaging is the loop's calibration length, read from the loop, not a number of its
    own, plus the one tick that asks the policy for its first target."""
    model, stats = policy_parts
    loop = leader_place_loop(rigs[0], PolicySlot(ACTPolicy(model, stats)), CAMERAS, rate_hz=RATE_HZ)
    loop.config.bias_calibration_s = calibration_ticks / RATE_HZ
    held = []
    tick = loop.tick

    def counted():
        held.append(not loop.engaged)
        return tick()

    loop.tick = counted
    rollout = LeaderRollout(rigs[0], loop, SEEDS[0], SECONDS)
    rollout.begin()
    assert rollout.fault is None and loop.engaged
    assert held == [True] * (calibration_ticks + 1)
