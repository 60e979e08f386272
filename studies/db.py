"""Database plumbing: the declarative base, engines tuned for SQLite, sessions, migrations.

SQLite is the default store (one file beside the data), so the engine is set up for
several processes writing at once: WAL journal (readers never block the writer),
a busy timeout (a second writer waits instead of failing) and ``BEGIN IMMEDIATE``
(a transaction takes the write lock when it starts, so a read-then-write transaction
cannot hit the deadlock SQLite answers with an immediate SQLITE_BUSY).
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import Connection, Engine, MetaData, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker

if TYPE_CHECKING:
    from alembic.config import Config

#: Version table of this package's Alembic history; the web app keeps its own.
VERSION_TABLE = "alembic_version_studies"

#: How long a SQLite writer waits for the lock before giving up.
SQLITE_BUSY_TIMEOUT_MS = 30_000

_NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    """Declarative base of the studies tables (named constraints, so batch migrations work)."""

    metadata = MetaData(naming_convention=_NAMING)


def default_database_url(data_dir: str | Path = "data") -> str:
    """The database file in ``data_dir`` (shared by the web app and the CLI).

    The environment (``GELLOFORCE_DATABASE_URL``, ``GELLOFORCE_DATA_DIR``) is read once,
    by the app's settings (``app/web/settings.py``), and handed down; this library reads
    no environment of its own."""
    return f"sqlite:///{Path(data_dir) / 'gelloforce.sqlite3'}"


def _is_sqlite_file(url: str) -> tuple[bool, Path | None]:
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return False, None
    database = parsed.database or ""
    if database in ("", ":memory:") or database.startswith("file:"):
        return True, None
    return True, Path(database)


def make_engine(url: str, *, echo: bool = False) -> Engine:
    """Create an engine for ``url`` (see :func:`default_database_url`).

    For a SQLite file the parent directory is created, and every connection gets WAL,
    foreign keys ON (SQLite ignores them otherwise, and deletion relies on cascades),
    ``secure_delete`` (deleted rows are overwritten, so a participant's deletion leaves no
    readable bytes in the file) and a busy timeout.
    """
    is_sqlite, path = _is_sqlite_file(url)
    if path is not None:
        path.expanduser().parent.mkdir(parents=True, exist_ok=True)
        make_private(path.expanduser())
    connect_args = {"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000} if is_sqlite else {}
    engine = create_engine(url, echo=echo, connect_args=connect_args)
    if is_sqlite:
        _configure_sqlite(engine, wal=path is not None)
    return engine


def make_private(path: Path) -> None:
    """Create the SQLite file 0600 (its WAL and SHM files inherit that mode), or tighten it.

    The file holds demographics, free-text feedback and password hashes; created with
    the process umask it was 0644, readable by every user on the machine.
    """
    if not path.exists():
        with contextlib.suppress(FileExistsError):
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    for candidate in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")):
        with contextlib.suppress(OSError):  # absent, or not ours to change
            mode = candidate.stat().st_mode & 0o777
            if mode & 0o077:
                os.chmod(candidate, mode & 0o700)


def _configure_sqlite(engine: Engine, *, wal: bool) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: sqlite3.Connection, _record: object) -> None:
        # Take over transaction control from the sqlite3 module so "begin" below decides.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            if wal:
                cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA secure_delete=ON")
            cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Connection) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")


def session_factory(engine: Engine) -> sessionmaker[Session]:
    """A session factory whose objects stay readable after commit (the CLI prints them)."""
    return sessionmaker(bind=engine, expire_on_commit=False)


def migrations_dir() -> Path:
    """Where the packaged Alembic scripts live (inside the installed package)."""
    return Path(__file__).resolve().parent / "migrations"


def alembic_config(engine: Engine | None = None) -> Config:
    """An Alembic ``Config`` built in code, so no alembic.ini is needed in the working dir."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.attributes["engine"] = engine
    return config


def upgrade_database(url: str, revision: str = "head") -> None:
    """Bring the studies tables of ``url`` to ``revision`` (default the newest).

    Safe to call on every start: a database already at ``revision`` is left alone; one
    created by an older version is migrated forward in place.
    """
    from alembic import command

    engine = make_engine(url)
    try:
        command.upgrade(alembic_config(engine), revision)
    finally:
        engine.dispose()


def downgrade_database(url: str, revision: str) -> None:
    """Step the studies tables back to ``revision`` (for tests and for undoing a release)."""
    from alembic import command

    engine = make_engine(url)
    try:
        command.downgrade(alembic_config(engine), revision)
    finally:
        engine.dispose()


def current_revision(url: str) -> str | None:
    """The studies schema revision stored in ``url``, or None for an empty database."""
    from alembic.runtime.migration import MigrationContext

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"version_table": VERSION_TABLE})
            return ctx.get_current_revision()
    finally:
        engine.dispose()


@contextlib.contextmanager
def foreign_keys_off_while_migrating(connection: Connection) -> Iterator[None]:
    """SQLite: foreign keys off while migrating, checked and back on afterwards.

    Both Alembic environments (the studies' and the web app's) migrate inside it.

    Batch mode rebuilds a table (copy it, DROP the old one, rename). With foreign keys on,
    that DROP deletes every row that references the table through ON DELETE CASCADE: a
    downgrade of the studies' 0003 took every recording of every session with it. SQLite ignores the
    PRAGMA inside a transaction, so it goes to the DB-API connection before Alembic's.
    """
    if connection.dialect.name != "sqlite":
        yield
        return
    cursor = connection.connection.cursor()
    cursor.execute("PRAGMA foreign_keys=OFF")
    try:
        yield
        violations = cursor.execute("PRAGMA foreign_key_check").fetchall()
        if violations:
            raise RuntimeError(f"the migration left rows without their parent: {violations}")
    finally:
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()
