"""A trained policy in the leader's place: ACT drives the follower with nobody at GELLO.

On the real rig nobody moves GELLO while a policy runs. Instead of writing a second
control loop for deployment, the policy is wrapped as a :class:`control.leader.Leader`:
each tick the loop reads this "leader", which looks at the follower's state and the
cameras, asks the policy for the next leader joint target and returns it as the
leader's position. Everything the teleoperation loop does on top then applies to the
policy too: the alignment check before engaging (a policy whose first target is far
from where the robot stands is refused, naming the joint), the ramp-in, the joint and
step limits, the collision check on ``tau_ext`` and the e-stop, as well as the recorder.
The feedback torque the loop computes for the leader has no device to go to and is
dropped.

The simulated rollouts of ``gelloforce eval`` and of the experiment put the policy here
too by default (``learning/evaluate.py``, rollout mode ``leader``): the paper's
deployment, where the policy's joint targets replace the leader and nothing reacts to
force but the policy itself.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.leader import LeaderState
from gelloforce.learning.observation import Observation

if TYPE_CHECKING:
    from gelloforce.control.follower.base import Follower, FollowerState
    from gelloforce.learning.policy import ACTPolicy, PolicySlot

Renderer = Callable[[str, int, int], np.ndarray]


class PolicyLeader:
    """An :class:`learning.policy.ACTPolicy` behind the leader interface.

    Args:
        policy: the trained policy (its config says which joints it reads as state).
        follower: the follower it drives (read for the state and ``tau_ext``).
        render: ``render(camera, width, height)``, e.g. ``HardwareRig.render``.
        cameras: camera name -> (H, W) the policy was trained on.
        env_state: for a policy that reads the objects' state (the diagnostic learner,
            simulation only), a callable that returns it each tick.
    """

    dof = 7

    def __init__(
        self,
        policy: ACTPolicy | PolicySlot,
        follower: Follower,
        render: Renderer,
        cameras: Mapping[str, tuple[int, int]],
        env_state: Callable[[], np.ndarray] | None = None,
    ) -> None:
        if policy.config.env_state_dim and env_state is None:
            raise ValueError("the policy reads the task's object state: pass env_state")
        missing = set(policy.camera_names) - set(cameras)
        if missing:
            raise ValueError(f"the policy reads cameras {sorted(missing)} that were not given")
        self.policy = policy
        self.follower = follower
        self.render = render
        self.cameras = {name: cameras[name] for name in policy.camera_names}
        self.env_state = env_state if policy.config.env_state_dim else None
        self._last: np.ndarray | None = None
        self._holding = False
        self.queries = 0

    def connect(self) -> None:
        """A fresh start: the policy's ensemble emptied, the policy asked from now on."""
        self.policy.reset()
        self._last = None
        self._holding = False

    def hold(self) -> None:
        """Until the next :meth:`connect`, read the follower's own pose without asking the
        policy: while the loop ticks disengaged before a rollout (the scene settles, the
        torque bias is calibrated), queries would only fill the ensemble with actions
        nobody executes."""
        self._holding = True

    def _state(self, follower_state: FollowerState) -> np.ndarray:
        if self.policy.config.state_source == "follower":
            return np.append(follower_state.q_rad, follower_state.gripper)
        # A leader-state policy: the leader is where this policy last put it.
        if self._last is None:
            return np.append(follower_state.q_rad, follower_state.gripper)
        return self._last

    @property
    def last_target(self) -> np.ndarray | None:
        """The policy's latest target (7 joints + gripper), None before its first."""
        return None if self._last is None else self._last.copy()

    def observation(self) -> Observation:
        """What the policy would see now (the follower's state, a fresh render of each
        camera, ``tau_ext``): for a query batched with other rollouts' before the tick,
        after which :meth:`read` finds its chunk in place and renders nothing."""
        return Observation(*self._observe(self.follower.state()))

    def needs_query(self) -> bool:
        """Whether this tick's :meth:`read` would query the policy."""
        return not self._holding and self.policy.needs_query()

    def _observe(
        self, fs: FollowerState
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray | None]:
        self.queries += 1
        images = {name: self.render(name, hw[1], hw[0]) for name, hw in self.cameras.items()}
        env = None if self.env_state is None else self.env_state()
        return self._state(fs), images, fs.tau_ext_nm, env

    def read(self) -> LeaderState:
        fs = self.follower.state()
        if self._holding:
            return self._held(fs)
        if self.policy.needs_query():  # else a batched query already gave this tick's
            self.policy.add_chunk(self.policy.predict_chunk(*self._observe(fs)))
        return self._leader_state(np.asarray(self.policy.step(), dtype=float), fs)

    @staticmethod
    def _held(fs: FollowerState) -> LeaderState:
        return LeaderState(
            q_rad=fs.q_rad.copy(),
            dq_rad_s=np.zeros(7),
            gripper=float(fs.gripper),
            current_ma=np.zeros(8),
            time_s=float(fs.time_s),
        )

    def _leader_state(self, target: np.ndarray, fs: FollowerState) -> LeaderState:
        """The policy's target (7 joints + gripper) as this tick's leader reading."""
        previous = self._last
        self._last = target
        dq = np.zeros(7) if previous is None else (target[:7] - previous[:7])
        return LeaderState(
            q_rad=target[:7].copy(),
            dq_rad_s=dq,  # per tick; the loop only uses the leader's position
            gripper=float(np.clip(target[7], 0.0, 1.0)),
            current_ma=np.zeros(8),
            time_s=float(fs.time_s),
        )

    #: How many ticks a query may span: one here (it runs inside the tick);
    #: :class:`learning.threaded_policy_leader.ThreadedPolicyLeader` allows a chunk.
    query_span_ticks = 1

    def command_torque(self, tau_nm: np.ndarray) -> np.ndarray:
        """No device to feel it: the feedback is dropped (zero current reported)."""
        return np.zeros(8)

    def max_torque_nm(self) -> np.ndarray:
        """No actuators: the loop's feedback saturates at zero (nothing is computed to be
        dropped, and nothing pretends a limit that no device has)."""
        return np.zeros(7)

    def zero_torque(self) -> None:
        return None

    def disconnect(self) -> None:
        return None


#: The share of a tick a policy query may take on a real-time loop: the tick must also
#: read the follower, render the cameras' frames and command the robot, and a query
#: that overruns makes the robot run slower than its demonstrations were recorded at.
QUERY_SHARE_OF_TICK = 0.5


class PolicyTooSlowError(ValueError):
    """A policy query takes too long for the loop's rate (the message says by how much)."""


def check_query_fits(
    leader: PolicyLeader, rate_hz: float, queries: int = 5, share: float = QUERY_SHARE_OF_TICK
) -> float:
    """Time ``queries`` policy queries on what the robot sees now (the cameras, the
    follower) and refuse to run when their median exceeds ``share`` of what the leader
    allows a query at ``rate_hz``: a tick for :class:`PolicyLeader` (the query runs inside
    the real-time tick, whose clock would otherwise fall behind, silently), a chunk for the
    threaded leader (``query_span_ticks``: past that, no chunk covers the step). The policy
    is left freshly reset (its ensemble empty). Returns the median in seconds. The first
    query is not counted (it warms the network up).

    Raises:
        PolicyTooSlowError: naming the query's time, the budget's and what to change.
    """
    if queries < 1 or rate_hz <= 0 or not 0 < share <= 1:
        raise ValueError("need queries >= 1, rate_hz > 0 and 0 < share <= 1")
    policy = leader.policy
    times = []
    for _ in range(queries + 1):
        observation = leader._observe(leader.follower.state())
        t0 = time.perf_counter()
        policy.predict_chunk(*observation)
        times.append(time.perf_counter() - t0)
    policy.reset()
    median = statistics.median(times[1:])
    span = leader.query_span_ticks
    period = 1.0 / rate_hz
    if median > share * span * period:
        where = (
            f"a tick is {period * 1e3:.0f} ms and a query inside it may take {share:.0%} of it"
            if span == 1
            else f"a chunk is {span} ticks ({span * period * 1e3:.0f} ms) and a query on "
            f"its own thread may take {share:.0%} of it"
        )
        remedy = (
            "Query on a thread of its own (--policy-query thread: the actions then lag by "
            "about a query), run the policy on a GPU (--device cuda), or train a smaller "
            "preset (cpu)"
            if span == 1
            else "Run the policy on a GPU (--device cuda), or train a smaller preset (cpu)"
        )
        raise PolicyTooSlowError(
            f"a policy query takes {median * 1e3:.0f} ms (median of {queries}) and the loop "
            f"runs at {rate_hz:g} Hz, the rate the policy was trained at: {where}. {remedy}"
        )
    return median
