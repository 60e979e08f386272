"""EstimateNoiseSource: a block of steps draws exactly what step-by-step sampling draws."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.follower.estimate_noise import EstimateNoise, EstimateNoiseSource


@pytest.mark.parametrize("n_steps", [1, 2, 20, 37])
def test_sampling_n_steps_at_once_is_bit_identical_to_one_at_a_time(n_steps):
    config = EstimateNoise(seed=5)
    stepwise, block = EstimateNoiseSource(config, 0.001), EstimateNoiseSource(config, 0.001)
    for _ in range(3):  # a few ticks, so the bias carries over between blocks
        for _ in range(n_steps):
            last = stepwise.sample()
        np.testing.assert_array_equal(block.sample(n_steps), last)
        np.testing.assert_array_equal(block.bias_nm, stepwise.bias_nm)


def test_sample_needs_at_least_one_step():
    with pytest.raises(ValueError, match="n_steps"):
        EstimateNoiseSource(EstimateNoise(), 0.001).sample(0)
