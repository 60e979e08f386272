"""A condition can switch the leader's compensation on (issue 17).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Existing conditions ran without compensation: false is what they were. A plain ADD
    # COLUMN, not batch mode: batch mode rebuilds the table, and on SQLite dropping the old
    # study_conditions would cascade to the sessions that reference it.
    op.add_column(
        "study_conditions",
        sa.Column("compensation", sa.Boolean(), nullable=False, server_default=sa.false()),
    )


def downgrade() -> None:
    # The same reason in reverse: SQLite (3.35+) drops a plain column in place, without the
    # table copy whose DROP TABLE would delete every session of the study's conditions.
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE study_conditions DROP COLUMN compensation")
    else:
        op.drop_column("study_conditions", "compensation")
