"""Server-side login sessions and login throttling.

The signed cookie now carries only a random session id (plus the CSRF token and flash
messages); the login itself is a row in ``app_sessions`` that logout deletes. Failed
logins are counted per user name and per client address in a sliding window; past the
limit every attempt is refused with 429 *before* the password is checked, so a guess
that happens to be right does not get in either. Unknown user names are checked against
a dummy hash, so a login takes as long for a name that does not exist as for one that
does (the time difference gave the user names away).
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from functools import cache

from sqlalchemy import delete
from sqlalchemy.orm import Session

from gelloforce.app.web.models import User, WebSession
from gelloforce.app.web.security.passwords import hash_password, verify_password
from gelloforce.app.web.security.tokens import hash_api_token

#: Key of the session id in the signed cookie.
SESSION_ID_KEY = "sid"


def start_session(db: Session, user: User, max_age_s: int) -> str:
    """Create a session row for ``user``; returns the id to put in the cookie."""
    now = datetime.now(UTC)
    db.execute(delete(WebSession).where(WebSession.expires_at < now))  # tidy while here
    raw = secrets.token_urlsafe(32)
    db.add(
        WebSession(
            id_hash=hash_api_token(raw),
            user_id=user.id,
            created_at=now,
            expires_at=now + timedelta(seconds=max_age_s),
        )
    )
    db.commit()
    return raw


def session_user(db: Session, raw: object) -> User | None:
    """The user of a live session id, or None (unknown, expired or logged out)."""
    if not isinstance(raw, str) or not raw or len(raw) > 200:
        return None
    row = db.get(WebSession, hash_api_token(raw))
    if row is None or row.expires_at <= datetime.now(UTC):
        return None
    return db.get(User, row.user_id)


def session_id_hash(raw: object) -> str | None:
    """The stored form of a session id from the cookie (what the 3D view's passes are
    bound to), or None for no id; the same hash as the session's row key."""
    if not isinstance(raw, str) or not raw or len(raw) > 200:
        return None
    return hash_api_token(raw)


def session_hash_live(db: Session, id_hash: str) -> bool:
    """Whether the session whose id hashes to ``id_hash`` is live (the 3D view's passes
    hold the hash, never the id itself)."""
    row = db.get(WebSession, id_hash)
    return row is not None and row.expires_at > datetime.now(UTC)


def end_session(db: Session, raw: object) -> None:
    """Delete the session (logout); a copied cookie is useless afterwards."""
    if isinstance(raw, str) and raw:
        db.execute(delete(WebSession).where(WebSession.id_hash == hash_api_token(raw)))
        db.commit()


@cache
def _dummy_hash() -> str:
    return hash_password(secrets.token_urlsafe(16))


def check_login(user: User | None, password: str) -> bool:
    """Verify ``password``; an unknown user costs the same scrypt as a known one."""
    if user is None:
        verify_password(password, _dummy_hash())
        return False
    return verify_password(password, user.password_hash)


@dataclass
class LoginThrottle:
    """Sliding-window count of failed logins per user name and per client address."""

    max_per_user: int = 5
    max_per_address: int = 20
    window_s: float = 300.0
    clock: Callable[[], float] = field(default=time.monotonic, repr=False)
    _failures: dict[tuple[str, str], deque[float]] = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def _recent(self, key: tuple[str, str], now: float) -> deque[float]:
        times = self._failures.setdefault(key, deque())
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[key]
            return deque()
        return times

    def retry_after_s(self, username: str, address: str) -> float:
        """0 if a login may be tried now, else the seconds until one may."""
        now = self.clock()
        waits = []
        with self._lock:
            limits = (
                (("user", username), self.max_per_user),
                (("addr", address), self.max_per_address),
            )
            for key, limit in limits:
                times = self._recent(key, now)
                if len(times) >= limit:
                    waits.append(times[len(times) - limit] + self.window_s - now)
        return max(waits, default=0.0)

    def failed(self, username: str, address: str) -> None:
        now = self.clock()
        with self._lock:
            if len(self._failures) > 10_000:  # bounded memory under a spray of names
                self._failures.clear()
            for key in (("user", username), ("addr", address)):
                self._failures.setdefault(key, deque()).append(now)

    def succeeded(self, username: str) -> None:
        with self._lock:
            self._failures.pop(("user", username), None)


def revoke_session_tokens(db: Session, raw: str) -> int:
    """Revoke the API tokens made by the login session ``raw``; returns how many."""
    from sqlalchemy import update

    from gelloforce.app.web.models import ApiToken, utcnow

    rows = db.scalars(
        update(ApiToken)
        .where(ApiToken.session_hash == hash_api_token(raw), ApiToken.revoked_at.is_(None))
        .values(revoked_at=utcnow())
        .returning(ApiToken.id)
    ).all()
    db.commit()
    return len(rows)
