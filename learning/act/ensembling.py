"""How a stream of predicted chunks becomes one action per control step.

Temporal ensembling (ACT): query the model every step; the action for step t is the
weighted mean of every chunk that covers t, with weights ``w_i = exp(-m * i)`` where
i = 0 is the **oldest** prediction (ACT's code stacks chunks by query time and applies
``exp(-k * arange(n))`` in that order, so older predictions weigh more, m = 0.01). The
weights are normalised to sum to 1; m = 0 is a plain mean, and the larger m the more
the oldest predictions dominate (m < 0 is not allowed: ACT's convention). Receding
horizon queries every n steps and plays the first n actions of each chunk (closed loop
every n ticks, smooth within); plain chunk execution queries every k steps and plays the
chunk out open-loop.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

#: Temporal ensembling's m in ACT (older predictions weigh ``exp(-m i)``): the default
#: everywhere a policy is rolled out.
ACT_ENSEMBLE_DECAY = 0.01


class ActionScheduler(Protocol):
    """Turns chunk predictions into one action per step."""

    def reset(self) -> None: ...

    def needs_query(self) -> bool:
        """Whether the model must be queried before the next :meth:`step`."""
        ...

    def add_chunk(self, chunk: np.ndarray, steps_ago: int = 0) -> None:
        """Record a (k, action_dim) chunk predicted from the observation of ``steps_ago``
        steps before the current one (0: this step's; more for a query that ran on a
        thread of its own while the loop went on)."""
        ...

    def step(self) -> np.ndarray:
        """The action for the current step; advances time by one step."""
        ...


def ensemble_weights(count: int, decay: float) -> np.ndarray:
    """Normalised weights for ``count`` predictions ordered oldest first."""
    weights = np.exp(-decay * np.arange(count))
    return weights / weights.sum()


class TemporalEnsembler:
    """ACT's temporal ensembling over all chunks that cover the current step.

    Chunks live in a preallocated ring of k slots (a chunk older than k steps covers
    nothing), so a step allocates nothing per stored chunk: it gathers one row of each
    covering chunk and takes their weighted mean, oldest first as in ACT.
    """

    def __init__(self, chunk_size: int, decay: float = ACT_ENSEMBLE_DECAY) -> None:
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        if decay < 0:
            raise ValueError(f"decay must be >= 0, got {decay}")
        self.chunk_size = chunk_size
        self.decay = decay
        self._weights = np.exp(-decay * np.arange(chunk_size))  # oldest first, unnormalised
        self._ring: np.ndarray | None = None  # (k slots, k steps, action_dim)
        self.reset()

    def reset(self) -> None:
        self._t = 0
        self._stored = 0  # chunks added since reset (slot of the i-th: i % k)
        self._query_t = np.full(self.chunk_size, -(10**9), dtype=np.int64)  # per slot
        self._queried_at: int | None = None

    def needs_query(self) -> bool:
        return self._queried_at != self._t

    def add_chunk(self, chunk: np.ndarray, steps_ago: int = 0) -> None:
        """A late chunk (``steps_ago`` > 0) is placed at the step it was predicted for: its
        first ``steps_ago`` rows are for steps already past and are never played."""
        chunk = np.asarray(chunk, dtype=np.float64)
        if chunk.ndim != 2 or chunk.shape[0] != self.chunk_size:
            raise ValueError(f"chunk must be ({self.chunk_size}, dim), got {chunk.shape}")
        if not 0 <= steps_ago < self.chunk_size:
            raise ValueError(
                f"steps_ago must be in 0..{self.chunk_size - 1} (an older chunk covers no "
                f"step from now on), got {steps_ago}"
            )
        if self._ring is None or self._ring.shape[2] != chunk.shape[1]:
            self._ring = np.empty((self.chunk_size, self.chunk_size, chunk.shape[1]))
        slot = self._stored % self.chunk_size
        self._ring[slot] = chunk
        self._query_t[slot] = self._t - steps_ago
        self._stored += 1
        self._queried_at = self._t - steps_ago

    def step(self) -> np.ndarray:
        offsets = self._t - self._query_t
        covering = np.flatnonzero((offsets >= 0) & (offsets < self.chunk_size))
        if covering.size == 0 or self._ring is None:
            raise RuntimeError("no chunk covers this step: call add_chunk first")
        covering = covering[np.argsort(self._query_t[covering], kind="stable")]  # oldest first
        weights = self._weights[: covering.size]
        rows = self._ring[covering, offsets[covering]]  # (n, action_dim)
        self._t += 1
        return weights @ rows / weights.sum()


class ChunkExecutor:
    """Plain action chunking: query every ``query_period`` steps (default k), play open-loop."""

    def __init__(self, chunk_size: int, query_period: int | None = None) -> None:
        period = chunk_size if query_period is None else query_period
        if not 1 <= period <= chunk_size:
            raise ValueError(f"query_period must be in 1..{chunk_size}, got {period}")
        self.chunk_size = chunk_size
        self.query_period = period
        self.reset()

    def reset(self) -> None:
        self._chunk: np.ndarray | None = None
        self._index = 0

    def needs_query(self) -> bool:
        return self._chunk is None or self._index >= self.query_period

    def add_chunk(self, chunk: np.ndarray, steps_ago: int = 0) -> None:
        if steps_ago != 0:
            raise ValueError(
                "plain and receding-horizon chunking query on their own schedule; a late "
                "(threaded) query needs temporal ensembling"
            )
        chunk = np.asarray(chunk, dtype=np.float64)
        if chunk.ndim != 2 or chunk.shape[0] != self.chunk_size:
            raise ValueError(f"chunk must be ({self.chunk_size}, dim), got {chunk.shape}")
        self._chunk = chunk
        self._index = 0

    def step(self) -> np.ndarray:
        if self._chunk is None or self._index >= self.query_period:
            raise RuntimeError("chunk exhausted: call add_chunk first")
        action = self._chunk[self._index]
        self._index += 1
        return action.copy()


def make_scheduler(
    execution: str,
    chunk_size: int,
    *,
    decay: float = ACT_ENSEMBLE_DECAY,
    query_period: int | None = None,
) -> ActionScheduler:
    """The scheduler for an execution mode (see :data:`SCHEDULERS`).

    ``decay`` is temporal ensembling's m; ``query_period`` is receding horizon's n (query
    every n steps, play the first n actions of each chunk; default k // 5 = 10 for
    k = 50); plain ``chunk`` plays whole chunks.
    """
    if execution not in SCHEDULERS:
        raise ValueError(f"execution must be one of {sorted(SCHEDULERS)}, got {execution!r}")
    if execution == "temporal_ensembling":
        return TemporalEnsembler(chunk_size, decay)
    if execution == "receding_horizon":
        period = max(1, chunk_size // 5) if query_period is None else query_period
        return ChunkExecutor(chunk_size, period)
    return ChunkExecutor(chunk_size)


#: Execution modes for :class:`learning.policy.ACTPolicy`: what each does.
SCHEDULERS: dict[str, str] = {
    "temporal_ensembling": "query every step, weighted mean of all chunks covering it",
    "receding_horizon": "query every n steps, play the first n actions of each chunk",
    "chunk": "query every k steps, play the whole chunk open-loop",
}
