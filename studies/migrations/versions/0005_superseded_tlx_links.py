"""A TLX link is superseded when a newer one is issued for the same form (issue 30, item 7).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-24
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Links issued before this revision stay as they were (NULL: not superseded). A plain
    # ADD COLUMN for the reason 0004 gives: no table copy on SQLite.
    op.add_column("study_tlx_tokens", sa.Column("superseded_at", sa.DateTime(), nullable=True))


def downgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE study_tlx_tokens DROP COLUMN superseded_at")
    else:
        op.drop_column("study_tlx_tokens", "superseded_at")
