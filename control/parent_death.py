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


def die_with_parent(sig: signal.Signals = signal.SIGTERM) -> None:
    """In the child (a ``preexec_fn`` or a pool ``initializer``): receive ``sig`` when the
    parent dies. A parent already gone before the call would never signal, so the child
    sends ``sig`` to itself at once. Elsewhere than Linux: nothing."""
    if not sys.platform.startswith("linux"):
        return
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, sig)
    if os.getppid() == 1:
        os.kill(os.getpid(), sig)
