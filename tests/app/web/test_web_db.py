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
                conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalar() == "app0004"
            )
        from alembic import command

        command.downgrade(alembic_config(engine), "base")  # the app's chain alone goes back
        after = set(inspect(engine).get_table_names())
        assert "app_jobs" not in after and "studies" in after
    finally:
        engine.dispose()


def test_a_token_made_before_app0003_gets_an_expiry_and_keeps_working(tmp_path: Path) -> None:
    """Issue 28 item 3: tokens had no expiry; after the upgrade an old one has 30 days
    left (not forever, not revoked by surprise), and the downgrade keeps it."""
    from datetime import UTC, datetime

    from alembic import command

    from gelloforce.app.web.security.tokens import hash_api_token

    url = f"sqlite:///{tmp_path / 'gelloforce.sqlite3'}"
    upgrade_all(url)
    engine = make_engine(url)
    try:
        command.downgrade(alembic_config(engine), "app0002")
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO app_users (id, username, password_hash, role, created_at) "
                    "VALUES (7, 'old', 'x', 'admin', '2026-12-01 00:00:00')"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO app_api_tokens (user_id, name, token_hash, created_at) "
                    "VALUES (7, 'legacy', :h, '2026-12-01 00:00:00')"
                ),
                {"h": hash_api_token("gf_old")},
            )
        command.upgrade(alembic_config(engine), "head")
        with engine.connect() as conn:
            expires, revoked = conn.execute(
                text("SELECT expires_at, revoked_at FROM app_api_tokens")
            ).one()
            scopes = conn.execute(text("SELECT scopes FROM app_api_tokens")).scalar()
        left = datetime.fromisoformat(str(expires)).replace(tzinfo=UTC) - datetime.now(UTC)
        assert 29 < left.total_seconds() / 86400 <= 30 and revoked is None
        assert scopes == "read studies control jobs tokens"  # app0004: what it could do before
        command.downgrade(alembic_config(engine), "app0002")
        with engine.connect() as conn:
            assert conn.execute(text("SELECT name FROM app_api_tokens")).scalar() == "legacy"
    finally:
        engine.dispose()
