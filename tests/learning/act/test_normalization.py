"""Tests for learning/act/normalization.py: round trips and constant columns."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gelloforce.learning.act.normalization import MIN_STD, NormStats

finite = st.floats(-100, 100, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, (12, 4), elements=finite), arrays(np.float64, (4,), elements=finite))
def test_normalize_round_trips(data: np.ndarray, probe: np.ndarray) -> None:
    stats = NormStats.from_arrays({"qpos": [data[:5], data[5:]]})
    back = stats.denormalize("qpos", stats.normalize("qpos", probe))
    np.testing.assert_allclose(back, probe, rtol=1e-9, atol=1e-9)
    restored = NormStats.from_dict(json.loads(json.dumps(stats.to_dict())))
    np.testing.assert_array_equal(restored.normalize("qpos", probe), stats.normalize("qpos", probe))


def test_statistics_and_constant_column() -> None:
    data = np.array([[0.0, 5.0], [2.0, 5.0], [4.0, 5.0]])
    stats = NormStats.from_arrays({"effort": [data]})
    np.testing.assert_allclose(stats.mean["effort"], [2.0, 5.0])
    np.testing.assert_allclose(stats.std["effort"], [np.std([0, 2, 4]), MIN_STD])
    normalised = stats.normalize("effort", data)
    np.testing.assert_allclose(normalised.mean(axis=0), [0.0, 0.0], atol=1e-12)
    assert np.all(np.isfinite(normalised))
