"""Waiting for a condition with a deadline, for tests that must hold on any machine.

A test that sleeps a fixed time and then asserts a state encodes the speed of the machine
it was written on: on a slower or loaded one the state comes later and the test fails
although the behaviour is right. These helpers poll the condition instead and fail with
what was awaited, once a deadline that is generous for any machine of the pool has passed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_for(
    predicate: Callable[[], T], timeout_s: float, what: str = "", poll_s: float = 0.05
) -> T:
    """The first truthy value of ``predicate()``; AssertionError naming ``what`` after
    ``timeout_s`` without one (the predicate is asked once more at the deadline)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    value = predicate()
    assert value, f"not within {timeout_s:g} s: {what or predicate}"
    return value
