"""The policy queried on a thread of its own, so that the real-time tick never waits for it.

:class:`learning.policy_leader.PolicyLeader` asks the network inside the loop's tick.
That is what the simulated rollouts evaluate, and it is fine while a query takes a small
share of a tick (``check_query_fits`` refuses one that does not). A larger model, or the
paper preset on a CPU (about 180 ms against a 20 ms tick), cannot run that way: the
real-time clock would fall behind and the robot would move slower than it was taught.

Here the tick only takes the observation (the follower's state, the cameras' latest
frames) and hands it to a worker thread when that thread is free; the worker runs the
network (torch releases the GIL for it) and hands back the chunk with the step it was
observed at. Temporal ensembling already averages chunks of different ages, so a chunk
that arrives ``n`` steps late is placed at the step it was predicted for and its first
``n`` actions, for steps already past, are never played (``add_chunk(..., steps_ago)``).
The cost is the lag itself: each action comes from observations at least one query old.
When no chunk covers the step any more (a query slower than a whole chunk), the read
raises :class:`control.leader.LeaderUnavailable`, which the loop counts as a failed bus
read: the follower holds once the watchdog trips; it never plays a stale target.

``latency_ticks`` makes the lag a fixed number of ticks instead of whatever the worker
takes: each chunk is used exactly that many ticks after its observation (the tick waits
for it if it is late). With a stepped clock that makes a rollout with deployment lag
reproducible; with 0 it is the tick-mode leader, query for query.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.leader import LeaderState, LeaderUnavailable
from gelloforce.learning.act.ensembling import TemporalEnsembler
from gelloforce.learning.policy_leader import PolicyLeader, Renderer

if TYPE_CHECKING:
    from gelloforce.control.follower.base import Follower
    from gelloforce.learning.policy import ACTPolicy, PolicySlot

#: How long the first step of a rollout may wait for its chunk (nothing moves before it:
#: the tick-mode leader waits as long, inside its tick). A first query this slow means a
#: broken device, not a slow one.
FIRST_CHUNK_TIMEOUT_S = 30.0

#: What ``predict_chunk`` takes: the state, the images, ``tau_ext``, the object state.
QueryInputs = tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, "np.ndarray | None"]


class PolicyQueryError(LeaderUnavailable):
    """The worker's query raised (the message names the exception); no target this tick."""


class PolicyQueryThread:
    """One query at a time off the caller's thread: :meth:`submit` an observation with
    its step, :meth:`take` the chunk when it is done. :meth:`forget` drops a query in
    flight (a new rollout: its chunk belongs to the last one)."""

    def __init__(
        self, predict: Callable[[QueryInputs], np.ndarray], name: str = "policy-query"
    ) -> None:
        self._predict = predict
        self._name = name
        self._cond = threading.Condition()
        self._request: tuple[int, int, QueryInputs] | None = None  # generation, step, obs
        self._result: tuple[int, np.ndarray | BaseException] | None = None  # step, chunk
        self._busy: int | None = None  # the generation of the query running, if any
        self._generation = 0
        self._closed = False
        self._thread: threading.Thread | None = None
        self.queries = 0

    def _running(self) -> bool:
        """A query of this generation is queued or running (a forgotten one may still be
        running; its chunk is dropped and the next request waits behind it)."""
        return self._request is not None or self._busy == self._generation

    def submit(self, step: int, observation: QueryInputs) -> None:
        with self._cond:
            if self._closed:
                raise RuntimeError("the policy's query thread is closed")
            if self._running() or self._result is not None:
                raise RuntimeError("a query is already in flight")
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
                self._thread.start()
            self._request = (self._generation, step, observation)
            self._cond.notify_all()

    def take(self, wait_s: float = 0.0) -> tuple[int, np.ndarray] | None:
        """The finished query's (step, chunk), waiting up to ``wait_s``; None if it is not
        done. A query that raised is raised here as :class:`PolicyQueryError`."""
        with self._cond:
            if wait_s > 0:
                self._cond.wait_for(lambda: self._result is not None or self._closed, wait_s)
            if self._result is None:
                return None
            step, chunk = self._result
            self._result = None
            self._cond.notify_all()
        if isinstance(chunk, BaseException):
            raise PolicyQueryError(f"policy query failed: {type(chunk).__name__}: {chunk}")
        return step, chunk

    def in_flight(self) -> bool:
        """A query submitted since the last :meth:`forget` is queued or running."""
        with self._cond:
            return self._running()

    def forget(self) -> None:
        """Drop whatever is queued, running or done: its chunk is never taken."""
        with self._cond:
            self._generation += 1
            self._request = None
            self._result = None

    def close(self, timeout_s: float = 5.0) -> None:
        with self._cond:
            self._closed = True
            self._request = None
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._request is not None or self._closed)
                if self._closed:
                    return
                assert self._request is not None
                generation, step, observation = self._request
                self._request = None
                self._busy = generation
            try:
                outcome: np.ndarray | BaseException = self._predict(observation)
            except Exception as exc:  # handed to the loop's thread, which faults safely
                outcome = exc
            with self._cond:
                self._busy = None
                self.queries += 1
                if generation == self._generation and not self._closed:
                    self._result = (step, outcome)  # a forgotten query's is dropped
                self._cond.notify_all()


class ThreadedPolicyLeader(PolicyLeader):
    """:class:`PolicyLeader` with its queries on :class:`PolicyQueryThread`.

    Args (beside :class:`PolicyLeader`'s):
        latency_ticks: None (real time): a chunk is used from the first tick after it is
            done, and the next query starts then. An int n: each chunk is used exactly n
            ticks after its observation (the tick waits for a late one), for a
            reproducible lag; 0 is the tick-mode leader. Must be below the chunk size.
        first_chunk_timeout_s: how long a rollout's first step waits for its chunk.
    """

    def __init__(
        self,
        policy: ACTPolicy | PolicySlot,
        follower: Follower,
        render: Renderer,
        cameras: Mapping[str, tuple[int, int]],
        env_state: Callable[[], np.ndarray] | None = None,
        *,
        latency_ticks: int | None = None,
        first_chunk_timeout_s: float = FIRST_CHUNK_TIMEOUT_S,
    ) -> None:
        super().__init__(policy, follower, render, cameras, env_state)
        scheduler = policy.scheduler
        if not isinstance(scheduler, TemporalEnsembler):
            raise ValueError(
                "a threaded query needs temporal ensembling (--execution "
                "temporal_ensembling): late chunks are placed at the step they were "
                "predicted for, which plain and receding-horizon chunking cannot do"
            )
        self.chunk_size = scheduler.chunk_size
        self.query_span_ticks = self.chunk_size
        if latency_ticks is not None and not 0 <= latency_ticks < self.chunk_size:
            raise ValueError(f"latency_ticks must be in 0..{self.chunk_size - 1}")
        if first_chunk_timeout_s <= 0:
            raise ValueError("first_chunk_timeout_s must be > 0")
        self.latency_ticks = latency_ticks
        self.first_chunk_timeout_s = first_chunk_timeout_s
        self._worker = PolicyQueryThread(lambda obs: self.policy.predict_chunk(*obs))
        self._step = 0
        self._submitted_at: int | None = None  # the step of the query in flight
        self._covered_until = -1  # the last step the chunks so far cover
        self._fault: str | None = None
        self.chunk_ages: list[int] = []
        """For each chunk used since the rollout began (:meth:`connect`), how many steps
        old its observation was when it was added."""

    def connect(self) -> None:
        super().connect()
        self._restart()

    def hold(self) -> None:
        super().hold()
        self._restart()

    def _restart(self) -> None:
        self._worker.forget()
        self._step = 0
        self._submitted_at = None
        self._covered_until = -1
        self._fault = None
        self.chunk_ages.clear()

    def disconnect(self) -> None:
        self._worker.close()

    def needs_query(self) -> bool:
        """Never batched from outside: queries are this leader's own thread's."""
        return False

    def _add(self, taken: tuple[int, np.ndarray]) -> None:
        observed_at, chunk = taken
        self._submitted_at = None
        age = self._step - observed_at
        if age >= self.chunk_size:
            return  # covers no step from now on; the coverage check below says so
        self.policy.add_chunk(chunk, steps_ago=age)
        self.chunk_ages.append(age)
        self._covered_until = max(self._covered_until, observed_at + self.chunk_size - 1)

    def _collect(self) -> None:
        """Add the query in flight's chunk if its time has come (waiting where it must)."""
        if self._submitted_at is None:
            return
        if self._covered_until < 0:  # a rollout's first chunk: nothing to play before it
            wait = self.first_chunk_timeout_s
        elif self.latency_ticks is None:
            wait = 0.0  # real time: taken if done, else the next tick looks again
        elif self._step < self._submitted_at + self.latency_ticks:
            return
        else:
            wait = self.first_chunk_timeout_s  # a fixed lag: the tick waits for it
        taken = self._worker.take(wait)
        if taken is None and wait > 0:
            raise self._faulted(
                f"the policy's query gave no chunk within {wait:g} s; nothing is commanded"
            )
        if taken is not None:
            self._add(taken)

    def _faulted(self, reason: str) -> LeaderUnavailable:
        """Latch: every read until the next connect/hold raises, since the ensemble's
        clock stopped with this tick and a later chunk could not be placed in time."""
        self._fault = reason
        return LeaderUnavailable(reason)

    def read(self) -> LeaderState:
        fs = self.follower.state()
        if self._holding:
            return self._held(fs)
        if self._fault is not None:
            raise LeaderUnavailable(self._fault)
        try:
            self._collect()
        except PolicyQueryError as exc:
            raise self._faulted(str(exc)) from exc
        if self._submitted_at is None:  # the worker is free: give it this tick's view
            self._worker.submit(self._step, self._observe(fs))
            self._submitted_at = self._step
            try:
                self._collect()  # a rollout's first step, or a lag of 0 ticks, waits here
            except PolicyQueryError as exc:
                raise self._faulted(str(exc)) from exc
        if self._covered_until < self._step:
            raise self._faulted(
                f"no policy chunk covers step {self._step}: the query in flight started "
                f"{self._step - (self._submitted_at or 0)} ticks ago, longer than a chunk "
                f"({self.chunk_size} ticks); the follower is not commanded from a stale target"
            )
        target = np.asarray(self.policy.step(), dtype=float)
        self._step += 1
        return self._leader_state(target, fs)
