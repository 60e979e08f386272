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
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.loop import LoopConfig, LoopSample, TeleopLoop
from gelloforce.control.safety import EngageRefused
from gelloforce.learning.policy_leader import PolicyLeader
from gelloforce.learning.rollout_modes import ROLLOUT_MODES

__all__ = [
    "POLICY_PHASE",
    "ROLLOUT_MODES",
    "LeaderRollout",
    "leader_place_loop",
    "query_together",
    "run_leader_rollout",
    "run_leader_rollouts",
]
from gelloforce.sim.episode_runner import EpisodeResult, describe_failure, settle

if TYPE_CHECKING:
    from gelloforce.control.loop import LoopSample
    from gelloforce.learning.policy import ACTPolicy, PolicySlot
    from gelloforce.sim.rig import SimRig

#: What the policy's phase is called in a rollout's phase counts.
POLICY_PHASE = "policy"


def _open(target: np.ndarray | None) -> bool | None:
    """Whether the policy's gripper target is open (None before its first target), for
    the success checks that count a nut only once it is let go."""
    return None if target is None else bool(target[7] < 0.5)


def leader_place_loop(
    rig: SimRig,
    policy: ACTPolicy | PolicySlot,
    cameras: dict[str, tuple[int, int]],
    *,
    rate_hz: float,
    latency_ticks: int | None = None,
) -> TeleopLoop:
    """The loop with ``policy`` as its leader on the simulated rig's follower, at the rate
    its training data were recorded at (``learning.evaluate.trained_rate_hz``); the
    virtual GELLO is not stepped (nobody holds it) and no feedback law runs.

    ``latency_ticks``: None queries inside the tick (Table I's rollouts); n queries on a
    thread of its own and uses each chunk n ticks after its observation, the lag of a
    robot whose queries take n ticks (``eval --robot --policy-query thread``;
    :class:`learning.threaded_policy_leader.ThreadedPolicyLeader`)."""
    env_state = None
    if policy.config.env_state_dim:  # the diagnostic learner reads the objects' poses

        def env_state() -> np.ndarray:
            return rig.task.env_state(rig.follower.model, rig.follower.data)

    if latency_ticks is None:
        leader = PolicyLeader(policy, rig.follower, rig.render, cameras, env_state)
    else:
        from gelloforce.learning.threaded_policy_leader import ThreadedPolicyLeader

        leader = ThreadedPolicyLeader(
            policy, rig.follower, rig.render, cameras, env_state, latency_ticks=latency_ticks
        )
    return TeleopLoop(
        leader,
        rig.follower,
        LoopConfig(rate_hz=rate_hz, controller="none", k_f=0.0),
        simulated=[rig.follower],
    )


class LeaderRollout:
    """One rollout on one rig, advanced a tick at a time, so that several can run side by
    side with their policy queries batched (:func:`run_leader_rollouts`).

    :meth:`begin` resets the scene to ``seed``, lets it settle with the policy holding,
    and engages the policy from where the arm stands; each :meth:`tick` is one engaged
    50 Hz tick, until the task's success check holds (then ``linger_s`` more, the policy
    still acting, so a settled scene is judged), a fault, or the time limit
    (:attr:`done`); :meth:`result` judges it as the other mode does: the task's check at
    the end, told whether the policy's last gripper target was open, and no fault. A
    policy whose first target is too far from the arm's pose to engage ends the rollout
    as a fault. ``on_tick(sample, target)`` sees every engaged tick and its target.
    """

    def __init__(
        self,
        rig: SimRig,
        loop: TeleopLoop,
        seed: int,
        max_duration_s: float,
        linger_s: float = 0.5,
        settle_ticks: int | None = None,
        on_tick: Callable[[LoopSample, np.ndarray], None] | None = None,
    ) -> None:
        if not isinstance(loop.leader, PolicyLeader):
            raise TypeError("a leader rollout needs a loop whose leader is a PolicyLeader")
        if max_duration_s <= 0:
            raise ValueError("max_duration_s must be > 0")
        self.rig, self.loop, self.seed = rig, loop, seed
        self.leader: PolicyLeader = loop.leader
        self.rate = loop.config.rate_hz
        self.max_ticks = int(max_duration_s * self.rate)
        self.linger_ticks = int(linger_s * self.rate)
        # As the demonstrations engaged (sim.experts.runner): after the loop's bias
        # calibration's length of holding, so a policy starts from a scene like theirs.
        self.settle_ticks = (
            loop.config.bias_calibration_ticks if settle_ticks is None else settle_ticks
        )
        self.on_tick = on_tick
        self.ticks = 0
        self.fault: str | None = None
        self.done = False
        self._linger_left: int | None = None
        self._target: np.ndarray | None = None
        self._wall0 = 0.0

    def begin(self) -> None:
        loop, leader = self.loop, self.leader
        self._wall0 = time.perf_counter()
        loop.disengage()
        self.rig.reset(self.seed)
        loop.clear_estop()  # a fault latched by the previous rollout was recorded there
        leader.hold()
        settle(loop, self.settle_ticks)
        leader.connect()  # a fresh ensemble
        loop.tick()  # the policy's first target: engaging checks the alignment against it
        try:
            loop.engage()
        except EngageRefused as exc:
            self.fault = f"engage refused: {exc}"
        self._target = leader.last_target
        self.done = self.fault is not None or self.max_ticks <= 0

    def tick(self) -> None:
        """One engaged tick (the policy queried unless a batched query came first)."""
        if self.done:
            raise RuntimeError("the rollout is over")
        sample = self.loop.tick()
        self.ticks += 1
        if sample.fault:
            self.fault = sample.fault
            self.done = True
            return
        self._target = target = self.leader.last_target
        if self.on_tick is not None and target is not None:
            self.on_tick(sample, target)
        model, data = self.rig.follower.model, self.rig.follower.data
        if self._linger_left is None and self.rig.task.success(
            model, data, gripper_open=_open(target)
        ):
            self._linger_left = self.linger_ticks
        if self._linger_left is not None:
            self._linger_left -= 1
            if self._linger_left <= 0:
                self.done = True
        if self.ticks >= self.max_ticks:
            self.done = True

    def result(self) -> EpisodeResult:
        """The judged outcome; the loop is disengaged."""
        rig, fault = self.rig, self.fault
        model, data = rig.follower.model, rig.follower.data
        success = bool(rig.task.success(model, data, gripper_open=_open(self._target)))
        success = success and fault is None
        metrics = {k: float(v) for k, v in rig.task.metrics(model, data).items()}
        failure = None if success else describe_failure(rig.task, model, data, fault)
        self.loop.disengage()
        return EpisodeResult(
            seed=self.seed,
            success=success,
            steps=self.ticks,
            sim_duration_s=self.ticks / self.rate,
            wall_duration_s=time.perf_counter() - self._wall0,
            metrics=metrics,
            phases={POLICY_PHASE: self.ticks} if self.ticks else {},
            fault=fault,
            timed_out=fault is None and self._linger_left is None,
            failure=failure,
        )


def run_leader_rollout(
    rig: SimRig,
    loop: TeleopLoop,
    seed: int,
    max_duration_s: float,
    linger_s: float = 0.5,
    settle_ticks: int | None = None,
    on_tick: Callable[[LoopSample, np.ndarray], None] | None = None,
) -> EpisodeResult:
    """One rollout on its own (:class:`LeaderRollout` says how it runs and is judged)."""
    rollout = LeaderRollout(rig, loop, seed, max_duration_s, linger_s, settle_ticks, on_tick)
    rollout.begin()
    while not rollout.done:
        rollout.tick()
    return rollout.result()


def query_together(policy: ACTPolicy, rollouts: Sequence[LeaderRollout]) -> int:
    """Give every rollout that must query this tick its chunk from one batched query of
    ``policy`` (the :class:`learning.policy.ACTPolicy` their slots share); returns how
    many were asked. Each leader then reads its chunk in :meth:`PolicyLeader.read`."""
    asking = [r.leader for r in rollouts if not r.done and r.leader.needs_query()]
    if asking:
        chunks = policy.predict_chunks([leader.observation() for leader in asking])
        for leader, chunk in zip(asking, chunks, strict=True):
            leader.policy.add_chunk(chunk)
    return len(asking)


def run_leader_rollouts(
    policy: ACTPolicy,
    slots: Sequence[tuple[SimRig, TeleopLoop]],
    seeds: Sequence[int],
    max_duration_s: float,
    *,
    on_start: Callable[[int, LeaderRollout], None] | None = None,
    on_end: Callable[[int, EpisodeResult], None] | None = None,
) -> list[EpisodeResult]:
    """Roll out on ``seeds`` with several rigs side by side in this process: each slot
    (a rig and its leader-place loop, whose leader holds a
    :class:`learning.policy.PolicySlot` of ``policy``) runs one rollout at a time and
    takes the next seed when it ends; at every tick the rollouts that must query do so in
    one batch. On a CPU one batched query of B observations costs far less than B single
    ones, and the rigs' physics and rendering interleave with it.

    Each rollout is the one :func:`run_leader_rollout` would run on its seed, except that
    its chunks come from a batch (equal up to float rounding). ``on_start(i, rollout)``
    is called as the i-th seed's rollout begins, ``on_end(i, result)`` as it ends.
    Returns the results in the order of ``seeds``.
    """
    if not slots:
        raise ValueError("at least one slot (rig, loop) is needed")
    results: dict[int, EpisodeResult] = {}
    queue = list(enumerate(seeds))[::-1]
    running: list[tuple[int, LeaderRollout]] = []

    def start(rig: SimRig, loop: TeleopLoop) -> None:
        while queue:
            index, seed = queue.pop()
            rollout = LeaderRollout(rig, loop, seed, max_duration_s)
            if on_start is not None:
                on_start(index, rollout)
            rollout.begin()
            if not rollout.done:
                running.append((index, rollout))
                return
            finish(index, rollout)  # refused at engage: the slot takes the next seed

    def finish(index: int, rollout: LeaderRollout) -> None:
        results[index] = rollout.result()
        if on_end is not None:
            on_end(index, results[index])

    for rig, loop in slots:
        start(rig, loop)
    while running:
        query_together(policy, [r for _, r in running])
        for index, rollout in list(running):
            rollout.tick()
            if rollout.done:
                running.remove((index, rollout))
                finish(index, rollout)
                start(rollout.rig, rollout.loop)
    return [results[i] for i in range(len(seeds))]
