"""The seqlocked shared-memory channel between the control process and the robot's."""

from __future__ import annotations

import numpy as np
import pytest

from gelloforce.control.follower.shm_channel import Layout, SharedBlock


@pytest.fixture
def block():
    owner = SharedBlock(Layout(state=4, target=3))
    yield owner
    owner.close()


def test_a_value_written_by_one_side_is_read_whole_by_the_other(block) -> None:
    other = SharedBlock(block.layout, name=block.name)  # the robot process attaches by name
    try:
        block.target.write(np.array([1.0, 2.0, 3.0]))
        values, seq = other.target.read()
        assert np.array_equal(values, [1.0, 2.0, 3.0]) and seq == 2
        assert np.array_equal(other.target.try_read()[0], values)
        other.write_text("the FR3 at 127.0.0.1: reflex")
        assert block.read_text() == "the FR3 at 127.0.0.1: reflex"
    finally:
        other.close()


def test_a_write_under_way_is_never_read_half_done(block) -> None:
    block.target.write(np.zeros(3))
    block.target._seq[0] += 1  # the writer is descheduled between its two increments
    block.target._data[:] = [9.0, 9.0, 0.0]
    # The 1 kHz loop's read gives up at once and keeps its last target...
    assert block.target.try_read() is None
    # ...and a patient read times out rather than returning the torn value.
    with pytest.raises(TimeoutError, match="never finished a write"):
        block.target.read(timeout_s=0.01)
    block.target._seq[0] += 1  # the write completes
    assert np.array_equal(block.target.try_read()[0], [9.0, 9.0, 0.0])
