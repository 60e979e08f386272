"""The web app's own tables (accounts, API tokens, jobs) and their migrations.

They share the SQLite file of the studies library but keep their own declarative base
and Alembic history (version table ``alembic_version_app``), so either package can be
migrated without knowing the other's tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import Engine, MetaData
from sqlalchemy.orm import DeclarativeBase

if TYPE_CHECKING:
    from alembic.config import Config

#: Version table of the web app's Alembic history (the studies library uses its own).
VERSION_TABLE = "alembic_version_app"

_NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class AppBase(DeclarativeBase):
    """Declarative base of the web app's tables (named constraints for batch migrations)."""

    metadata = MetaData(naming_convention=_NAMING)


def migrations_dir() -> Path:
    return Path(__file__).resolve().parent / "migrations"


def alembic_config(engine: Engine) -> Config:
    """An Alembic config built in code, bound to ``engine`` (no alembic.ini needed)."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.attributes["engine"] = engine
    return config


def upgrade_app_database(engine: Engine, revision: str = "head") -> None:
    """Bring the web app's tables to ``revision``; a no-op when already there."""
    from alembic import command

    command.upgrade(alembic_config(engine), revision)


def upgrade_all(url: str) -> None:
    """Run both migration chains on ``url``: the studies library's, then the web app's."""
    from gelloforce.studies.db import make_engine, upgrade_database

    upgrade_database(url)
    engine = make_engine(url)
    try:
        upgrade_app_database(engine)
    finally:
        engine.dispose()
