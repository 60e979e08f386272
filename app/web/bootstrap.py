"""First run: create the experimenter account so the console can be reached at all."""

from __future__ import annotations

import logging
import secrets

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from gelloforce.app.web.models import User
from gelloforce.app.web.security.passwords import hash_password
from gelloforce.app.web.settings import Settings

log = logging.getLogger(__name__)


def ensure_admin(sessions: sessionmaker[Session], settings: Settings) -> str | None:
    """Create ``settings.admin_user`` when no account exists yet.

    The password is ``GELLOFORCE_ADMIN_PASSWORD`` if set; otherwise one is generated and
    returned (the caller prints it once; it is stored only hashed). Returns None when
    accounts already exist or the password came from the environment.
    """
    with sessions.begin() as db:
        if db.scalar(select(func.count()).select_from(User)):
            return None
        generated = None
        password = settings.admin_password
        if not password:
            password = generated = secrets.token_urlsafe(12)
        db.add(User(username=settings.admin_user, password_hash=hash_password(password)))
    if generated:
        message = (
            f"created experimenter account {settings.admin_user!r} with password {generated!r} "
            "(shown once; set GELLOFORCE_ADMIN_PASSWORD to choose it)"
        )
        print(message, flush=True)
    return generated


def create_user(
    sessions: sessionmaker[Session], username: str, password: str, role: str = "experimenter"
) -> User:
    """Add an account (used by tests and by ``gelloforce serve --add-user``)."""
    if not username.strip() or len(username) > 64:
        raise ValueError("username must be 1-64 characters")
    with sessions.begin() as db:
        if db.scalar(select(User.id).where(User.username == username)) is not None:
            raise ValueError(f"user {username!r} already exists")
        user = User(username=username, password_hash=hash_password(password), role=role)
        db.add(user)
    return user
