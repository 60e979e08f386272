"""API tokens carry scopes (issue 28, item 3): what a stolen one could open is what its
script needed. Tokens made before keep every scope, as they worked until now.

Revision ID: app0004
Revises: app0003
Create Date: 2026-12-24
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "app0004"
down_revision = "app0003"
branch_labels = None
depends_on = None

#: What a token made before this revision could do: everything.
LEGACY_SCOPES = "read studies control jobs tokens"


def upgrade() -> None:
    with op.batch_alter_table("app_api_tokens") as batch:
        batch.add_column(
            sa.Column("scopes", sa.String(200), nullable=False, server_default=LEGACY_SCOPES)
        )


def downgrade() -> None:
    with op.batch_alter_table("app_api_tokens") as batch:
        batch.drop_column("scopes")
