"""Transaction helpers shared by the service modules."""

from __future__ import annotations

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from gelloforce.studies.errors import StudyValidationError


def commit(session: Session, what: str) -> None:
    """Commit, or roll back and turn a constraint violation into a clear StudyValidationError."""
    try:
        session.commit()
    except IntegrityError as exc:
        session.rollback()
        raise StudyValidationError(f"{what}: {exc.orig}") from exc
    except Exception:
        session.rollback()
        raise


def checkpoint_wal(session: Session) -> None:
    """Fold the WAL back into the file and truncate it, so deleted pages do not linger there."""
    bind = session.get_bind()
    if bind.dialect.name != "sqlite":
        return
    # On the DB-API connection itself: through SQLAlchemy the PRAGMA would run inside a
    # transaction it begins, where SQLite refuses to checkpoint ("table is locked").
    with bind.engine.connect() as conn:
        raw = conn.connection.dbapi_connection
        if raw is not None:
            raw.cursor().execute("PRAGMA wal_checkpoint(TRUNCATE)")
