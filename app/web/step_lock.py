"""Whether a study step (a practice or a trial) is in progress, cheaply and often.

During a step the rig is the study's: the API refuses controller, gain and recording
changes (``refuse_during_study_step``), and the 3D view's drag handle must not move the
simulated hand either. Viser has no login of its own, so any client of its port could
drag the handle; the viewer asks this lock before it sends a hand target. The answer is
read from the database at most every ``max_age_s`` (a drag sends up to 30 targets a
second).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sqlalchemy.orm import Session


class StudyStepLock:
    def __init__(self, sessions: Callable[[], Session], max_age_s: float = 0.5) -> None:
        self._sessions = sessions
        self.max_age_s = max_age_s
        self._checked_at = -float("inf")
        self._active: str | None = None
        self._lock = threading.Lock()

    def active(self) -> str | None:
        """``"<code>'s <kind> with <label>"`` while a step runs, else None."""
        with self._lock:
            if time.monotonic() - self._checked_at >= self.max_age_s:
                self._active = self._read()
                self._checked_at = time.monotonic()
            return self._active

    def _read(self) -> str | None:
        from gelloforce.studies import steps_in_progress

        with self._sessions() as db:
            active = [(p.code, s.kind, s.condition_label) for p, s in steps_in_progress(db)]
            db.commit()
        if not active:
            return None
        code, kind, label = active[0]
        return f"{code}'s {kind} with {label}"
