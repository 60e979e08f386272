"""A child process that dies with its parent, however the parent dies.

Two places start children that must not outlive whoever started them: the web app's
control process (an orphan would keep the rig's ports and the servos' torque) and the
experiment's pool workers (an orphan would keep writing into a leg's folder that the
next sitting resumes or empties). Both ask Linux for a signal on the parent's death
(``prctl(PR_SET_PDEATHSIG)``) from inside the child. It lives here, the lowest layer
that starts processes, so ``app`` and ``learning`` share one copy.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
# Loaded here, in the parent: a dlopen inside a forked child of a threaded process can
# deadlock on a lock another thread held at the fork.
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent(sig: signal.Signals, parent_pid: int) -> None:
    """In the child (a ``preexec_fn`` or a pool ``initializer``): receive ``sig`` when
    the parent, ``parent_pid`` (its pid, taken in the parent before the child starts),
    dies. A parent gone before the call would never signal, so the child then exits at
    once, with ``os._exit`` rather than a signal to itself: a forked child still has its
    parent's Python signal handlers (uvicorn's SIGTERM handler would swallow it). Nothing
    elsewhere than Linux."""
    if _LIBC is None:
        return
    _LIBC.prctl(_PR_SET_PDEATHSIG, int(sig))
    if os.getppid() != parent_pid:
        os._exit(128 + int(sig))
