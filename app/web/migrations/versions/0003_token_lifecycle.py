"""API tokens expire, can be revoked, and remember the login session that made them
(issue 28, item 3).

Revision ID: app0003
Revises: app0002
Create Date: 2026-12-24
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import sqlalchemy as sa
from alembic import op

revision = "app0003"
down_revision = "app0002"
branch_labels = None
depends_on = None

#: Tokens made before this revision had no expiry; they get this long from the upgrade.
LEGACY_TTL = timedelta(days=30)


def upgrade() -> None:
    with op.batch_alter_table("app_api_tokens") as batch:
        batch.add_column(sa.Column("expires_at", sa.DateTime(), nullable=True))
        batch.add_column(sa.Column("revoked_at", sa.DateTime(), nullable=True))
        batch.add_column(sa.Column("session_hash", sa.String(64), nullable=True))
    expiry = (datetime.now(UTC) + LEGACY_TTL).replace(tzinfo=None)
    op.execute(
        sa.text("UPDATE app_api_tokens SET expires_at = :e WHERE expires_at IS NULL").bindparams(
            e=expiry
        )
    )


def downgrade() -> None:
    with op.batch_alter_table("app_api_tokens") as batch:
        batch.drop_column("session_hash")
        batch.drop_column("revoked_at")
        batch.drop_column("expires_at")
