"""ORM models of the web app: experimenter accounts, API tokens and jobs."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import DateTime, ForeignKey, Integer, String, Text, TypeDecorator
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import Mapped, mapped_column

from gelloforce.app.web.db import AppBase
from gelloforce.app.web.security.scopes import TOKEN_SCOPES

#: A token row made without scopes (a test's, a legacy one): every scope.
ALL_TOKEN_SCOPES = " ".join(TOKEN_SCOPES)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite stores them naive)."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; pass an aware datetime")
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


def utcnow() -> datetime:
    return datetime.now(UTC)


class User(AppBase):
    """An account that may run studies, drive the rig and launch jobs."""

    __tablename__ = "app_users"

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    """``scrypt$n$r$p$salt$hash`` (see app.web.security.passwords)."""
    role: Mapped[str] = mapped_column(String(20), default="experimenter")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class ApiToken(AppBase):
    """A bearer token for scripts; only its SHA-256 is stored, the token is shown once."""

    __tablename__ = "app_api_tokens"

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("app_users.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(100), default="")
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    """After this the token opens nothing (every token made since app0003 has one)."""
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    session_hash: Mapped[str | None] = mapped_column(String(64))
    """The login session that made it: logging out of that session revokes it."""
    scopes: Mapped[str] = mapped_column(String(200), default=ALL_TOKEN_SCOPES)
    """Space-separated (``app/web/security/scopes.py``); what a request with it may do."""

    def usable(self, now: datetime) -> bool:
        return self.revoked_at is None and (self.expires_at is None or now < self.expires_at)


class Job(AppBase):
    """One training, evaluation or experiment process and what became of it."""

    __tablename__ = "app_jobs"

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    params_json: Mapped[str] = mapped_column(Text)
    argv_json: Mapped[str] = mapped_column(Text, default="[]")
    status: Mapped[str] = mapped_column(String(16), default="queued")
    """queued, running, succeeded, failed, cancelled or lost."""
    pid: Mapped[int | None] = mapped_column(Integer)
    pgid: Mapped[int | None] = mapped_column(Integer)
    proc_start_ticks: Mapped[int | None] = mapped_column(Integer)
    """Field 22 of /proc/<pid>/stat at launch: tells our process from a recycled pid."""
    exit_code: Mapped[int | None] = mapped_column(Integer)
    reason: Mapped[str] = mapped_column(Text, default="")
    """Why a job failed, was cancelled or lost, in words."""
    cancel_requested_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("app_users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class WebSession(AppBase):
    """A logged-in browser. The cookie holds only a random id; this row is the login.

    Logout deletes the row, so a cookie copied before logout is worthless after it (a
    signed-cookie session stayed valid for its whole 12 h lifetime). Only the SHA-256 of
    the id is stored, like API tokens: a copy of the database opens no session.
    """

    __tablename__ = "app_sessions"

    id_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("app_users.id", ondelete="CASCADE"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
