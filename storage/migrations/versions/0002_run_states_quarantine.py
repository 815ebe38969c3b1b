"""run states own pause/stop requests (pausing, stopping); quarantined demonstrations

Revision ID: 0002
Revises: 0001
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # A pending request becomes the status it stands for.
    op.execute("UPDATE runs SET status = 'pausing' WHERE status = 'running' AND control = 'pause'")
    op.execute("UPDATE runs SET status = 'stopping' WHERE status = 'running' AND control = 'stop'")
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.drop_column("control")
    with op.batch_alter_table("demonstrations", schema=None) as batch_op:
        batch_op.add_column(sa.Column("rejected_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("rejected_reason", sa.Text(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("demonstrations", schema=None) as batch_op:
        batch_op.drop_column("rejected_reason")
        batch_op.drop_column("rejected_at")
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("control", sa.String(length=16), nullable=True))
    op.execute("UPDATE runs SET control = 'pause', status = 'running' WHERE status = 'pausing'")
    op.execute("UPDATE runs SET control = 'stop', status = 'running' WHERE status = 'stopping'")
