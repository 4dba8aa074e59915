"""run quality verdict

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("engine_status", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("quality_verdict", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("certified_coverage", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("longest_gap_s", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("quality", sa.JSON(), nullable=True))
        batch_op.create_index("ix_runs_quality_verdict", ["quality_verdict"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.drop_index("ix_runs_quality_verdict")
        batch_op.drop_column("quality")
        batch_op.drop_column("longest_gap_s")
        batch_op.drop_column("certified_coverage")
        batch_op.drop_column("quality_verdict")
        batch_op.drop_column("engine_status")
