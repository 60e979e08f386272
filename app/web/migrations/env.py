"""Alembic environment of the web app's tables (own version table; studies tables ignored)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from alembic import context

import gelloforce.app.web.models  # noqa: F401 - registers the tables on AppBase.metadata
from gelloforce.app.web.db import VERSION_TABLE, AppBase
from gelloforce.studies.db import foreign_keys_off_while_migrating

if TYPE_CHECKING:
    from alembic.runtime.environment import NameFilterParentNames, NameFilterType

target_metadata = AppBase.metadata


def include_name(
    name: str | None, type_: NameFilterType, parent_names: NameFilterParentNames
) -> bool:
    """Only our own tables, so autogenerate never proposes dropping the studies library's."""
    if type_ == "table":
        return name in target_metadata.tables
    return True


def run_online() -> None:
    engine = context.config.attributes["engine"]
    with engine.connect() as connection, foreign_keys_off_while_migrating(connection):
        context.configure(
            connection=connection,
            target_metadata=target_metadata,
            version_table=VERSION_TABLE,
            include_name=include_name,
            render_as_batch=True,
            compare_type=True,
        )
        with context.begin_transaction():
            context.run_migrations()


run_online()
