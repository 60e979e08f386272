"""Whether this machine lets the tests' processes use SCHED_FIFO (root or CAP_SYS_NICE)."""

from __future__ import annotations

from gelloforce.control.realtime_setup import fifo_allowed


def may_use_fifo() -> bool:
    """What the tests expect of the real-time set-up here (the product's own check)."""
    return fifo_allowed()
