"""Whether this machine lets the tests' processes use SCHED_FIFO (root or CAP_SYS_NICE)."""

from __future__ import annotations

import os


def may_use_fifo() -> bool:
    """Try SCHED_FIFO 1 on the calling thread and put its scheduling back."""
    original = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    os.sched_setscheduler(0, original[0], original[1])
    return True
