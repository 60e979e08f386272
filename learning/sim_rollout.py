"""A simulated rollout with the policy in the leader's place: the paper's deployment.

In the paper, and on the robot path of this project (:mod:`learning.robot_eval`), the
trained policy's joint targets replace the leader: nobody holds GELLO and no feedback
torque reaches anything. The labels the policy was trained on are the leader's
positions, so this is also the mode in which its output means what it was taught.
Here the same :class:`control.loop.TeleopLoop` drives the simulated follower with a
:class:`learning.policy_leader.PolicyLeader`: the alignment check before engaging, the
ramp-in, the joint and step limits and the collision guard all apply, and the only
thing that reacts to force is the policy (through its ``tau_ext`` input, if it has one).

The older mode, the policy moving the simulated operator's hand on the virtual GELLO
(:func:`sim.episode_runner.run_episode` with :class:`learning.evaluate.PolicyOperator`),
keeps the FP feedback in the loop: it is kept as rollout mode ``operator_hand``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gelloforce.control.loop import LoopConfig, LoopSample, TeleopLoop
from gelloforce.control.safety import EngageRefused
from gelloforce.learning.policy_leader import PolicyLeader
from gelloforce.learning.rollout_modes import ROLLOUT_MODES

__all__ = ["POLICY_PHASE", "ROLLOUT_MODES", "leader_place_loop", "run_leader_rollout"]
from gelloforce.sim.episode_runner import EpisodeResult, describe_failure, settle

#: What the policy's phase is called in a rollout's phase counts.
POLICY_PHASE = "policy"


def _open(target: np.ndarray | None) -> bool | None:
    """Whether the policy's gripper target is open (None before its first target), for
    the success checks that count a nut only once it is let go."""
    return None if target is None else bool(target[7] < 0.5)


def leader_place_loop(rig: Any, policy: Any, cameras: dict[str, tuple[int, int]]) -> TeleopLoop:
    """The 50 Hz loop with ``policy`` as its leader on the simulated rig's follower; the
    virtual GELLO is not stepped (nobody holds it) and no feedback law runs."""
    env_state = None
    if policy.config.env_state_dim:  # the diagnostic learner reads the objects' poses

        def env_state() -> np.ndarray:
            return rig.task.env_state(rig.follower.model, rig.follower.data)

    leader = PolicyLeader(policy, rig.follower, rig.render, cameras, env_state)
    return TeleopLoop(
        leader,
        rig.follower,
        LoopConfig(rate_hz=50.0, controller="none", k_f=0.0),
        simulated=[rig.follower],
    )


def run_leader_rollout(
    rig: Any,
    loop: TeleopLoop,
    seed: int,
    max_duration_s: float,
    linger_s: float = 0.5,
    settle_ticks: int = 25,
    on_tick: Callable[[LoopSample, np.ndarray], None] | None = None,
) -> EpisodeResult:
    """Reset the scene to ``seed``, engage the policy from where the arm stands and run
    until the task's success check holds (then ``linger_s`` more, the policy still
    acting, so a settled scene is judged) or the time limit.

    Success is judged as in the other mode: the task's check at the end, told whether
    the policy's last gripper target was open, and no fault. A policy whose first
    target is too far from the arm's pose to engage ends the rollout as a fault.
    ``on_tick(sample, target)`` sees every engaged tick and the policy's target.
    """
    leader = loop.leader
    if not isinstance(leader, PolicyLeader):
        raise TypeError("run_leader_rollout needs a loop whose leader is a PolicyLeader")
    if max_duration_s <= 0:
        raise ValueError("max_duration_s must be > 0")
    wall0 = time.perf_counter()
    loop.disengage()
    rig.reset(seed)
    loop.clear_estop()  # a fault latched by the previous rollout was recorded there
    leader.hold()
    settle(loop, settle_ticks)
    leader.connect()  # a fresh ensemble
    loop.tick()  # the policy's first target: engaging checks the alignment against it
    rate = loop.config.rate_hz
    ticks = 0
    fault: str | None = None
    linger_left: int | None = None
    model, data = rig.follower.model, rig.follower.data
    try:
        loop.engage()
    except EngageRefused as exc:
        fault = f"engage refused: {exc}"
    target = leader.last_target
    for _ in range(0 if fault else int(max_duration_s * rate)):
        sample = loop.tick()
        ticks += 1
        if sample.fault:
            fault = sample.fault
            break
        target = leader.last_target
        if on_tick is not None and target is not None:
            on_tick(sample, target)
        if linger_left is None and rig.task.success(model, data, gripper_open=_open(target)):
            linger_left = int(linger_s * rate)
        if linger_left is not None:
            linger_left -= 1
            if linger_left <= 0:
                break
    success = bool(rig.task.success(model, data, gripper_open=_open(target))) and fault is None
    metrics = {k: float(v) for k, v in rig.task.metrics(model, data).items()}
    failure = None if success else describe_failure(rig.task, model, data, fault)
    loop.disengage()
    return EpisodeResult(
        seed=seed,
        success=success,
        steps=ticks,
        sim_duration_s=ticks / rate,
        wall_duration_s=time.perf_counter() - wall0,
        metrics=metrics,
        phases={POLICY_PHASE: ticks} if ticks else {},
        fault=fault,
        timed_out=fault is None and linger_left is None,
        failure=failure,
    )
