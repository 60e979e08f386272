"""Tests for learning/act/ensembling.py on a synthetic stream of chunks."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.learning.act.ensembling import ChunkExecutor, TemporalEnsembler, ensemble_weights


def chunk_from(t0: int, k: int) -> np.ndarray:
    """Chunk queried at t0: entry j predicts step t0 + j with value 100 * t0 + (t0 + j)."""
    return np.array([[100.0 * t0 + t0 + j] for j in range(k)])


def test_weights_favour_the_oldest_prediction() -> None:
    weights = ensemble_weights(5, 0.01)
    assert weights.sum() == pytest.approx(1.0)
    assert np.all(np.diff(weights) < 0)  # i = 0 (oldest) weighs most, as in ACT's code
    np.testing.assert_allclose(
        weights, np.exp(-0.01 * np.arange(5)) / np.exp(-0.01 * np.arange(5)).sum()
    )


def test_ensembling_averages_all_covering_chunks_oldest_first() -> None:
    k, decay = 4, 0.5  # a large decay makes an ordering mistake visible
    ens = TemporalEnsembler(k, decay)
    for t in range(10):
        assert ens.needs_query()
        ens.add_chunk(chunk_from(t, k))
        assert not ens.needs_query()
        action = ens.step()
        t0s = list(range(max(0, t - k + 1), t + 1))  # queries still covering step t
        predictions = np.array([100.0 * t0 + t for t0 in t0s])  # oldest first
        expected = (ensemble_weights(len(t0s), decay) * predictions).sum()
        assert action[0] == pytest.approx(expected)
    ens.reset()
    with pytest.raises(RuntimeError, match="no chunk"):
        ens.step()


def test_chunk_execution_queries_every_k_steps() -> None:
    k = 3
    executor = ChunkExecutor(k)
    queries, actions = [], []
    for t in range(7):
        if executor.needs_query():
            queries.append(t)
            executor.add_chunk(chunk_from(t, k))
        actions.append(executor.step()[0])
    assert queries == [0, 3, 6]
    assert actions == [0, 1, 2, 303, 304, 305, 606]


def test_bad_chunks_are_rejected() -> None:
    with pytest.raises(ValueError, match="chunk must be"):
        TemporalEnsembler(4).add_chunk(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="query_period"):
        ChunkExecutor(4, query_period=5)


def test_a_late_chunk_is_placed_at_the_step_it_was_predicted_for() -> None:
    """A query that ran on its own thread arrives ``steps_ago`` steps late: its rows for
    steps already past are never played, the rest average with the chunks they meet."""
    k, decay = 5, 0.5
    ens = TemporalEnsembler(k, decay)
    ens.add_chunk(chunk_from(0, k))
    assert ens.step()[0] == 0.0  # step 0 from the chunk of step 0
    assert ens.step()[0] == 1.0
    # At step 2 the chunk observed at step 0... is old; one observed at step 1 arrives now.
    ens.add_chunk(chunk_from(1, k), steps_ago=1)
    action = ens.step()[0]  # step 2: row 2 of chunk 0 and row 1 of chunk 1, oldest first
    expected = ensemble_weights(2, decay) @ np.array([2.0, 100.0 + 2.0])
    assert action == pytest.approx(expected)
    # The same stream as if chunk 1 had arrived in time gives the same step 2.
    on_time = TemporalEnsembler(k, decay)
    on_time.add_chunk(chunk_from(0, k))
    on_time.step()
    on_time.add_chunk(chunk_from(1, k))
    on_time.step()
    assert on_time.step()[0] == pytest.approx(action)


def test_a_chunk_too_old_to_cover_any_step_or_from_the_future_is_refused() -> None:
    ens = TemporalEnsembler(4)
    with pytest.raises(ValueError, match="steps_ago must be in 0..3"):
        ens.add_chunk(chunk_from(0, 4), steps_ago=4)
    with pytest.raises(ValueError, match="steps_ago"):
        ens.add_chunk(chunk_from(0, 4), steps_ago=-1)
    with pytest.raises(ValueError, match="temporal ensembling"):
        ChunkExecutor(4).add_chunk(chunk_from(0, 4), steps_ago=1)
