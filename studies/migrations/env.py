"""Alembic environment of the studies tables (own version table; other packages' tables ignored)."""

from __future__ import annotations

from collections.abc import MutableMapping
from typing import Any

from alembic import context

import gelloforce.studies.models  # noqa: F401 - registers the tables on Base.metadata
from gelloforce.studies.db import (
    VERSION_TABLE,
    Base,
    default_database_url,
    foreign_keys_off_while_migrating,
    make_engine,
)

target_metadata = Base.metadata


def include_name(name: str | None, type_: str, parent_names: MutableMapping[Any, Any]) -> bool:
    """Only look at our own tables, so autogenerate never proposes dropping the web app's."""
    if type_ == "table":
        return name in target_metadata.tables
    return True


def _configure(**kwargs: Any) -> None:
    context.configure(
        target_metadata=target_metadata,
        version_table=VERSION_TABLE,
        include_name=include_name,
        # SQLite cannot ALTER most things; batch mode copies the table instead.
        render_as_batch=True,
        compare_type=True,
        **kwargs,
    )


def run_offline() -> None:
    url = context.config.get_main_option("sqlalchemy.url")
    _configure(url=url, literal_binds=True, dialect_opts={"paramstyle": "named"})
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    # studies.db.upgrade_database passes its engine in; the alembic CLI (studies/alembic.ini)
    # falls back to the URL from the config or the default database URL.
    given = context.config.attributes.get("engine")
    owned = given is None
    engine = given or make_engine(
        context.config.get_main_option("sqlalchemy.url") or default_database_url()
    )
    try:
        with engine.connect() as connection, foreign_keys_off_while_migrating(connection):
            _configure(connection=connection)
            with context.begin_transaction():
                context.run_migrations()
    finally:
        if owned:
            engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
