"""know your teacher: gold queries (queries.gold), why a query was asked (queries.explanation),
a teacher's hold on a run by the gold gate (run_access.held_at, hold_released_at), and labels an
admin dropped (labels.dropped_at)

Revision ID: 0007
Revises: 0006
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.add_column(sa.Column("gold", sa.Boolean(), nullable=False, server_default=sa.false()))
        batch_op.add_column(sa.Column("explanation", sa.JSON(), nullable=True))
    with op.batch_alter_table("run_access", schema=None) as batch_op:
        batch_op.add_column(sa.Column("held_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("hold_released_at", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.add_column(sa.Column("dropped_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.drop_column("dropped_at")
    with op.batch_alter_table("run_access", schema=None) as batch_op:
        batch_op.drop_column("hold_released_at")
        batch_op.drop_column("held_at")
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.drop_column("explanation")
        batch_op.drop_column("gold")
