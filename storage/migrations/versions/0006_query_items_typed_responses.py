"""queries of k clips and typed responses: a query's clips become rows of query_items, and a
label's string becomes the typed JSON response the learner reads (version 1)

Revision ID: 0006
Revises: 0005
"""

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

RESPONSES = {
    "first": {"kind": "preference", "choice": "first"},
    "second": {"kind": "preference", "choice": "second"},
    "equal": {"kind": "preference", "choice": "equal"},
    "skip": {"kind": "cant_tell"},
}
"""Every label a version-5 database can hold, and its response."""

queries = sa.table(
    "queries", sa.column("id", sa.Integer), sa.column("first_id", sa.Integer), sa.column("second_id", sa.Integer)
)
items = sa.table(
    "query_items",
    sa.column("query_id", sa.Integer),
    sa.column("position", sa.Integer),
    sa.column("trajectory_id", sa.Integer),
)
labels = sa.table(
    "labels",
    sa.column("label", sa.String),
    sa.column("response", sa.JSON),
    sa.column("response_version", sa.Integer),
)


def upgrade() -> None:
    op.create_table(
        "query_items",
        sa.Column("query_id", sa.Integer(), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(["query_id"], ["queries.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["trajectory_id"], ["trajectories.id"]),
        sa.PrimaryKeyConstraint("query_id", "position"),
    )
    op.create_index(op.f("ix_query_items_trajectory_id"), "query_items", ["trajectory_id"], unique=False)
    for position, column in ((0, queries.c.first_id), (1, queries.c.second_id)):
        op.execute(
            items.insert().from_select(
                ["query_id", "position", "trajectory_id"],
                sa.select(queries.c.id, sa.literal(position), column),
            )
        )
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.add_column(sa.Column("kind", sa.String(length=16), nullable=False, server_default="preference"))
        batch_op.drop_column("first_id")
        batch_op.drop_column("second_id")
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.alter_column("kind", server_default=None)

    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.add_column(sa.Column("response", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("response_version", sa.Integer(), nullable=True))
    conn = op.get_bind()
    found = {row[0] for row in conn.execute(sa.select(labels.c.label).distinct())}
    unknown = found - set(RESPONSES)
    if unknown:  # nothing is converted rather than a label lost
        raise RuntimeError(f"labels table holds labels this migration does not know: {sorted(unknown)}")
    for label, response in RESPONSES.items():
        conn.execute(labels.update().where(labels.c.label == label).values(response=response, response_version=1))
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.alter_column("response", existing_type=sa.JSON(), nullable=False)
        batch_op.alter_column("response_version", existing_type=sa.Integer(), nullable=False)
        batch_op.drop_column("label")


def downgrade() -> None:
    conn = op.get_bind()
    if conn.execute(sa.text("SELECT count(*) FROM query_items WHERE position > 1")).scalar():
        raise RuntimeError("queries of more than two clips cannot be stored by version 5")
    label_of = {json.dumps(r, sort_keys=True): label for label, r in RESPONSES.items()}
    rows = conn.execute(sa.text("SELECT id, response FROM labels")).all()
    back: dict[str, list[int]] = {}
    for label_id, response in rows:
        value = json.loads(response) if isinstance(response, str) else response
        label = label_of.get(json.dumps(value, sort_keys=True))
        if label is None:
            raise RuntimeError("rankings and ratings cannot be stored by version 5")
        back.setdefault(label, []).append(label_id)
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.add_column(sa.Column("label", sa.String(length=8), nullable=True))
    update = sa.text("UPDATE labels SET label = :label WHERE id IN :ids").bindparams(
        sa.bindparam("ids", expanding=True)
    )
    for label, ids in back.items():
        conn.execute(update, {"label": label, "ids": ids})
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.alter_column("label", existing_type=sa.String(length=8), nullable=False)
        batch_op.drop_column("response_version")
        batch_op.drop_column("response")
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.add_column(sa.Column("first_id", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("second_id", sa.Integer(), nullable=True))
    for position, name in ((0, "first_id"), (1, "second_id")):
        pick = "SELECT trajectory_id FROM query_items WHERE query_items.query_id = queries.id AND position = "
        conn.execute(sa.text(f"UPDATE queries SET {name} = ({pick}{position})"))
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.alter_column("first_id", existing_type=sa.Integer(), nullable=False)
        batch_op.alter_column("second_id", existing_type=sa.Integer(), nullable=False)
        batch_op.create_foreign_key("fk_queries_first_id", "trajectories", ["first_id"], ["id"])
        batch_op.create_foreign_key("fk_queries_second_id", "trajectories", ["second_id"], ["id"])
        batch_op.drop_column("kind")
    op.drop_index(op.f("ix_query_items_trajectory_id"), table_name="query_items")
    op.drop_table("query_items")
