"""The participant links the session page shows, kept on the server (not in the cookie).

Each issued TLX link used to be added to the experimenter's session cookie and never
removed: after 50 participants the cookie passed 4 KB, Chromium stopped storing it, and
the 60th participant's page showed no link or QR code. The links now live here, in the
web process, keyed by participant and TLX step (``<participant id>:<period>:<condition>``),
bounded, and shared by every experimenter's browser. Only the token's hash reaches the
database (the studies library), so after a web restart the page simply offers to issue
a new link.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

#: Links kept at most (oldest dropped first): far more than a study has TLX steps.
MAX_LINKS = 10_000


class TlxLinkStore:
    """Thread-safe, bounded map from a TLX step's key to its live link token."""

    def __init__(self, max_links: int = MAX_LINKS) -> None:
        self.max_links = max_links
        self._links: OrderedDict[str, str] = OrderedDict()
        self._lock = threading.Lock()

    def put(self, key: str, token: str) -> None:
        with self._lock:
            self._links[key] = token
            self._links.move_to_end(key)
            while len(self._links) > self.max_links:
                self._links.popitem(last=False)

    def get(self, key: str) -> str | None:
        with self._lock:
            return self._links.get(key)

    def drop_participant(self, participant_id: int, keep: str | None = None) -> None:
        """Forget a participant's links except ``keep`` (the step now showing)."""
        prefix = f"{participant_id}:"
        with self._lock:
            for key in [k for k in self._links if k.startswith(prefix) and k != keep]:
                del self._links[key]

    def __len__(self) -> int:
        return len(self._links)
