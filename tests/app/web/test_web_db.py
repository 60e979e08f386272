"""Both migration chains in one SQLite file, each with its own version table (app/web/db.py)."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import inspect, text

from gelloforce.app.web.db import VERSION_TABLE, alembic_config, upgrade_all
from gelloforce.studies.db import make_engine


def test_both_chains_share_the_file_and_keep_their_own_versions(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'gelloforce.sqlite3'}"
    upgrade_all(url)
    upgrade_all(url)  # a second start is a no-op
    engine = make_engine(url)
    try:
        tables = set(inspect(engine).get_table_names())
        assert {
            "app_users",
            "app_api_tokens",
            "app_jobs",
            "app_sessions",
            "studies",
            "study_tlx_responses",
        } <= tables
        assert {VERSION_TABLE, "alembic_version_studies"} <= tables
        with engine.connect() as conn:
            assert (
                conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalar() == "app0002"
            )
        from alembic import command

        command.downgrade(alembic_config(engine), "base")  # the app's chain alone goes back
        after = set(inspect(engine).get_table_names())
        assert "app_jobs" not in after and "studies" in after
    finally:
        engine.dispose()
