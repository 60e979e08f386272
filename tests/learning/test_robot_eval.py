"""A policy leading the follower with nobody at GELLO (robot evaluation), on the MuJoCo Panda.

The same code runs on a real robot (``gelloforce eval --robot``); here the follower is the
simulated one and the experimenter's start and verdict are scripted.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.clock import SteppedClock
from gelloforce.control.leader import LeaderUnavailable
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.control.safety import EngageRefused
from gelloforce.episode import list_episodes, load_episode
from gelloforce.learning.policy import ACTPolicy
from gelloforce.learning.policy_leader import PolicyLeader, PolicyTooSlowError
from gelloforce.learning.robot_eval import evaluate_on_robot, run_policy_rollout
from gelloforce.learning.threaded_policy_leader import ThreadedPolicyLeader
from gelloforce.sim.rig import SimRigConfig, build_sim_rig
from tests.learning.recorded_episode import HOME, REACH, train_small_on_reach
from tests.waiting import wait_for

CAMERAS = {"wrist": (24, 32)}

#: One worker trains the module's policy, not both (``-n 2 --dist loadgroup``).
pytestmark = pytest.mark.xdist_group("robot_eval")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    # 100 steps, not the helper's 250: these tests need a policy that reaches, not the
    # overfit one (test_overfit_recorded_episode.py checks that). Here the follower gets
    # 0.78 of the reach (needed: 0.4) and setup takes ~30 s instead of ~2 min, which on a
    # loaded machine ran past the 300 s pytest timeout.
    return train_small_on_reach(tmp_path_factory.mktemp("robot_eval"), steps=100)[1]


@pytest.fixture
def rig():
    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    yield rig
    rig.close()


def _policy_loop(rig, run_dir, leader_class=PolicyLeader, **options):
    policy = ACTPolicy.load(run_dir, which="last")
    leader = leader_class(policy, rig.follower, rig.render, CAMERAS, **options)
    loop = TeleopLoop(
        leader,
        rig.follower,
        LoopConfig(rate_hz=50.0, controller="none"),
        clock=SteppedClock(50.0),
        simulated=[rig.follower],
    )
    loop.run(lambda: False, max_ticks=loop.config.bias_calibration_ticks)  # start-up
    return loop, leader


def test_the_policy_leads_the_follower_and_each_rollout_is_labelled(rig, run_dir, tmp_path):
    loop, leader = _policy_loop(rig, run_dir)
    recorder = EpisodeRecorder(50.0, RecordingConfig(cameras=CAMERAS), rig)
    loop.listeners.append(recorder.on_sample)
    started = []

    def wait_for_start(i: int) -> None:
        started.append(i)
        rig.reset(0)  # the experimenter puts the scene and the arm back

    result = evaluate_on_robot(
        loop,
        leader,
        run_dir,
        "nut_assembly",
        rollouts=2,
        max_duration_s=1.6,
        wait_for_start=wait_for_start,
        judge=lambda rollout: rollout.index == 0,
        recorder=recorder,
        record_dir=tmp_path / "rollouts",
    )
    assert started == [0, 1]
    assert [r.success for r in result.rollouts] == [True, False]
    assert result.success_rate == 0.5
    assert all(
        r.ended_by == "time limit" and r.duration_s == pytest.approx(1.6) for r in result.rollouts
    )
    saved = list_episodes(tmp_path / "rollouts")
    assert len(saved) == 2
    episode = load_episode(saved[0], load_images=False)
    assert episode.metadata["operator"] == "policy" and episode.metadata["success"] is True
    # The follower reached out the way the demonstration did: along the demonstrated
    # direction, by a good part of its amplitude (closed loop it runs late, see
    # results/table1_small_cpu/README.md, so the peak is not compared in time).
    reach = episode.follower_qpos[:, :7] - HOME
    along = reach @ REACH / np.dot(REACH, REACH)
    assert along.max() > 0.4, along.max()
    assert leader.queries > 2 * 80


def test_a_policy_far_from_where_the_robot_stands_is_refused(rig, run_dir):
    loop, leader = _policy_loop(rig, run_dir)
    # Move the arm far outside everything the policy saw (joint 1 never left
    # [home, home + 0.4] in the demonstration), so its first target cannot be near.
    moved = HOME + np.array([-1.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(150):
        rig.follower.command(moved, 0.0)
        rig.follower.advance(0.02)
    with pytest.raises(EngageRefused, match="joint 1"):
        run_policy_rollout(loop, leader, max_duration_s=1.0)
    assert not loop.engaged


def test_robot_evaluation_refuses_without_a_terminal(run_dir, capsys):
    from gelloforce.app.cli import main

    argv = ["eval", "--run", str(run_dir), "--task", "drawer_opening", "--robot", "127.0.0.1"]
    assert main(argv) == 2
    assert "interactive" in capsys.readouterr().err
    argv = ["eval", "--run", str(run_dir), "--task", "nut_assembly", "--camera-source", "wrist=0"]
    assert main(argv) == 2
    assert "--robot" in capsys.readouterr().err
    # A snapshot by its step (what an experiment's selection chose): named if not kept.
    argv = ["eval", "--run", str(run_dir), "--task", "nut_assembly", "--policy", "step700"]
    assert main(argv) == 2
    assert "no snapshot" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["eval", "--run", str(run_dir), "--task", "nut_assembly", "--policy", "stepx"])
    assert "expected best, last, step<N> or selected" in capsys.readouterr().err
    # A run outside an experiment has no selection to name.
    argv = ["eval", "--run", str(run_dir), "--task", "nut_assembly", "--policy", "selected"]
    assert main(argv) == 2
    assert "is not a leg of an experiment" in capsys.readouterr().err
    argv = ["eval", "--run", str(run_dir), "--task", "nut_assembly", "--policy-query", "thread"]
    assert main(argv) == 2
    assert "for rollouts on a robot" in capsys.readouterr().err


def test_a_simulated_rollout_in_the_leaders_place_sends_the_policys_targets(rig, run_dir):
    """Rollout mode ``leader`` (issue 26, the paper's deployment): the follower is
    commanded the policy's own joint targets (after the ramp-in, exactly), the virtual
    GELLO is never stepped, no feedback torque is computed, and the policy is not asked
    while the scene settles before engaging."""
    from gelloforce.learning.sim_rollout import leader_place_loop, run_leader_rollout

    policy = ACTPolicy.load(run_dir, which="last")
    loop = leader_place_loop(rig, policy, CAMERAS, rate_hz=LoopConfig.rate_hz)
    seen: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    gello_time = rig.gello.time_s
    result = run_leader_rollout(
        rig,
        loop,
        seed=2000,
        max_duration_s=2.0,
        on_tick=lambda sample, target: seen.append(
            (sample.q_target.copy(), target.copy(), sample.tau_leader.copy())
        ),
    )
    assert result.fault is None and result.steps == len(seen) == 100
    assert result.phases == {"policy": 100}
    assert loop.leader.queries == len(seen) + 1  # + the first target, none while settling
    assert rig.gello.time_s == gello_time  # nobody holds GELLO: it is not simulated
    ramp_ticks = int(loop.config.safety.ramp_s * loop.config.rate_hz)
    for q_target, target, tau_leader in seen[ramp_ticks + 1 :]:
        np.testing.assert_allclose(q_target, target[:7], atol=1e-12)
        assert not np.any(tau_leader)
    # The policy reaches: the follower moved with it, away from home.
    assert np.abs(rig.follower.state().q_rad - HOME).max() > 0.1


def test_evaluate_rolls_out_in_the_leaders_place_by_default_and_names_the_mode(run_dir):
    from gelloforce.learning.evaluate import evaluate

    leader = evaluate(run_dir, "nut_assembly", 1, progress=False, max_duration_s=0.6, which="last")
    hand = evaluate(
        run_dir,
        "nut_assembly",
        1,
        progress=False,
        max_duration_s=0.6,
        which="last",
        rollout_mode="operator_hand",
    )
    assert leader.rollouts[0]["rollout_mode"] == "leader"
    assert hand.rollouts[0]["rollout_mode"] == "operator_hand"
    assert leader.rollouts[0]["steps"] == hand.rollouts[0]["steps"] == 30
    with pytest.raises(ValueError, match="rollout_mode must be one of"):
        evaluate(run_dir, "nut_assembly", 1, progress=False, rollout_mode="hand")


def test_a_policy_too_slow_for_the_loops_rate_is_refused_before_it_moves_anything(rig, run_dir):
    """On the robot a query runs inside the real-time tick: one that takes longer than
    its share of a tick would make the robot run slower than the demonstrations, with
    nothing said. `eval --robot` times queries on what the robot sees and refuses."""
    from gelloforce.learning.policy_leader import (
        QUERY_SHARE_OF_TICK,
        PolicyTooSlowError,
        check_query_fits,
    )

    policy = ACTPolicy.load(run_dir, which="last")
    leader = PolicyLeader(policy, rig.follower, rig.render, CAMERAS)
    median = check_query_fits(leader, 1.0)  # a one-second tick: any query fits
    assert 0 < median < QUERY_SHARE_OF_TICK
    assert policy.needs_query()  # left freshly reset: its first step needs a chunk
    fast = 1.0 / (QUERY_SHARE_OF_TICK * median) * 100  # a tick 1/100 of what it needs
    with pytest.raises(PolicyTooSlowError, match=r"a policy query takes .* ms .* Hz"):
        check_query_fits(leader, fast)
    q0 = rig.follower.state().q_rad.copy()
    np.testing.assert_array_equal(rig.follower.state().q_rad, q0)  # nothing commanded


# -- the policy queried on a thread of its own (eval --robot --policy-query thread) --------


def _threaded_loop(rig, run_dir, **options) -> tuple[TeleopLoop, ThreadedPolicyLeader]:
    return _policy_loop(rig, run_dir, ThreadedPolicyLeader, **options)


def _targets(loop: TeleopLoop, leader, ticks: int) -> list[np.ndarray]:
    seen: list[np.ndarray] = []
    loop.listeners.append(lambda sample: seen.append(sample.q_target.copy()))
    leader.connect()
    loop.run(lambda: False, max_ticks=loop.tick_count + 1)
    loop.engage()
    loop.run(lambda: False, max_ticks=loop.tick_count + ticks)
    return seen


def test_a_threaded_query_with_no_lag_is_the_tick_query_target_for_target(run_dir):
    """With ``latency_ticks=0`` every chunk is waited for in its own tick: the same
    rollout as the tick-mode leader's, so the thread changes nothing but where the
    network runs."""
    runs = []
    for make in (_policy_loop, lambda r, d: _threaded_loop(r, d, latency_ticks=0)):
        rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
        try:
            loop, leader = make(rig, run_dir)
            runs.append(_targets(loop, leader, 40))
            leader.disconnect()
        finally:
            rig.close()
    tick, threaded = (np.array(r) for r in runs)
    assert tick.shape == threaded.shape == (41, 7)
    np.testing.assert_allclose(threaded, tick, atol=1e-9)


def test_with_a_fixed_lag_each_chunk_is_used_that_many_ticks_after_its_observation(rig, run_dir):
    loop, leader = _threaded_loop(rig, run_dir, latency_ticks=3)
    seen = _targets(loop, leader, 60)
    leader.disconnect()
    assert loop.engaged and loop.safety.fault is None
    # The first chunk is waited for (nothing to play before it); each later one is used
    # exactly 3 ticks after what it saw, and a new query starts then: one per 3 ticks.
    assert leader.chunk_ages[0] == 0 and set(leader.chunk_ages[1:]) == {3}
    assert len(leader.chunk_ages) == 20  # observed at steps 0, then 1, 4, ..., 55
    assert np.abs(seen[-1] - HOME).max() > 0.05  # the policy still leads the follower


def test_the_tick_never_waits_for_a_query_in_flight_and_a_chunk_run_out_holds_the_robot(
    rig, run_dir
):
    """Real time: while a query runs (here held by a gate) the ticks go on from the
    chunks already there; when none covers the step any more, the read fails, the
    loop's leader watchdog trips and the follower holds; the leader stays faulted until
    a fresh start."""
    import threading

    loop, leader = _threaded_loop(rig, run_dir)
    predict = leader.policy.predict_chunk
    gate = threading.Event()
    gate.set()

    def gated(*observation):
        assert gate.wait(30)
        return predict(*observation)

    leader.policy.predict_chunk = gated  # the real network, behind a gate
    leader.connect()
    loop.run(lambda: False, max_ticks=loop.tick_count + 1)  # the first chunk: waited for
    loop.engage()
    # Let the second query (submitted at step 1) finish, then hold every later one.
    wait_for(lambda: not leader._worker.in_flight(), 30, "the query done")
    gate.clear()
    loop.run(lambda: False, max_ticks=loop.tick_count + 2)
    assert leader._worker.in_flight()  # the third query is held...
    chunk = leader.chunk_size
    loop.run(lambda: False, max_ticks=loop.tick_count + chunk - 3)
    assert loop.engaged and loop.bus_errors == 0  # ...and the ticks went on without it
    loop.run(lambda: False, max_ticks=loop.tick_count + 5)
    assert not loop.engaged and loop.bus_errors >= 3
    assert "no policy chunk covers step" in loop.safety.fault
    assert "stopped answering" in loop.safety.fault
    gate.set()  # the late chunk arrives: too late, the leader stays faulted
    wait_for(lambda: not leader._worker.in_flight(), 30, "the query done")
    with pytest.raises(LeaderUnavailable, match="no policy chunk"):
        leader.read()
    leader.connect()  # a fresh rollout starts clean
    leader.read()
    leader.disconnect()


def test_a_failing_query_faults_the_leader_with_its_reason(rig, run_dir):
    loop, leader = _threaded_loop(rig, run_dir)

    def broken(*observation):
        raise RuntimeError("CUDA error: device lost")

    leader.policy.predict_chunk = broken
    leader.connect()
    with pytest.raises(LeaderUnavailable, match="RuntimeError: CUDA error: device lost"):
        leader.read()
    with pytest.raises(LeaderUnavailable, match="device lost"):  # latched
        leader.read()
    leader.disconnect()


def test_the_threaded_query_may_take_a_chunk_not_a_tick_and_needs_ensembling(rig, run_dir):
    from gelloforce.learning.policy_leader import QUERY_SHARE_OF_TICK, check_query_fits

    tick_leader = PolicyLeader(
        ACTPolicy.load(run_dir, which="last"), rig.follower, rig.render, CAMERAS
    )
    median = check_query_fits(tick_leader, 1.0)
    rate = 4.0 / (QUERY_SHARE_OF_TICK * median)  # a tick a quarter of what a query needs
    with pytest.raises(PolicyTooSlowError, match="--policy-query thread"):
        check_query_fits(tick_leader, rate)
    threaded = ThreadedPolicyLeader(
        ACTPolicy.load(run_dir, which="last"), rig.follower, rig.render, CAMERAS
    )
    assert threaded.chunk_size >= 20  # so a chunk is many ticks: the query fits
    check_query_fits(threaded, rate)
    threaded.disconnect()
    with pytest.raises(ValueError, match="temporal ensembling"):
        ThreadedPolicyLeader(
            ACTPolicy.load(run_dir, which="last", execution="chunk"),
            rig.follower,
            rig.render,
            CAMERAS,
        )


def test_simulated_rollouts_with_deployment_lag_are_reproducible_and_say_so(run_dir):
    """``eval --query-latency-ticks n``: the lag a robot meets with its queries on their
    own thread, measured in simulation. With 0 the rollout is Table I's, outcome for
    outcome; with a lag it repeats exactly, and the outcome records the lag."""
    from gelloforce.learning.evaluate import evaluate

    def run(**options):
        return evaluate(
            run_dir, "nut_assembly", 1, progress=False, max_duration_s=0.6, which="last", **options
        ).rollouts[0]

    tick = run()
    no_lag = run(latency_ticks=0)
    assert no_lag["metrics"] == pytest.approx(tick["metrics"], abs=1e-9)
    assert no_lag["query_latency_ticks"] == 0 and "query_latency_ticks" not in tick
    lagged = [run(latency_ticks=5) for _ in range(2)]
    assert lagged[0]["metrics"] == lagged[1]["metrics"]  # reproducible
    assert lagged[0]["query_latency_ticks"] == 5
    with pytest.raises(ValueError, match="latency_ticks needs rollout_mode 'leader'"):
        run(latency_ticks=2, rollout_mode="operator_hand")
