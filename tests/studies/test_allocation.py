"""Permuted-block generation (pure): balance per block, reproducibility from the seed."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gelloforce.studies.allocation import generate_block, generate_table, validate_block_size


@given(seed=st.integers(0, 2**63 - 1), block=st.integers(0, 1000), half=st.integers(1, 5))
def test_every_block_is_exactly_balanced(seed, block, half):
    items = generate_block(seed, block, 2 * half)
    assert sorted(items) == ["AB"] * half + ["BA"] * half


def test_reproducible_from_seed_and_seed_matters():
    assert generate_table(42, 4, 25) == generate_table(42, 4, 25)
    assert generate_table(42, 4, 25) != generate_table(43, 4, 25)


def test_stable_across_versions():
    # Pinned: the algorithm is ours (SHA-256 based), so this must never change, or stored
    # allocation tables could no longer be regenerated from their seeds.
    assert generate_table(12345, 4, 3) == [
        "BA",
        "AB",
        "BA",
        "AB",
        "BA",
        "AB",
        "AB",
        "BA",
        "BA",
        "BA",
        "AB",
        "AB",
    ]


def test_orders_vary_between_blocks():
    blocks = {tuple(generate_block(7, b, 4)) for b in range(50)}
    assert len(blocks) == 6  # all C(4, 2) arrangements appear


@pytest.mark.parametrize("bad", [0, 3, -2, 2.0, True])
def test_bad_block_sizes_refused(bad):
    with pytest.raises(ValueError, match="block size"):
        validate_block_size(bad)
