"""quota claims: a user's uses of a suite's daily submission quota, one row per slot

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "quota_claims",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("suite_id", sa.Integer(), nullable=False),
        sa.Column("owner_id", sa.Integer(), nullable=False),
        sa.Column("slot", sa.Integer(), nullable=False),
        sa.Column("claimed_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(["owner_id"], ["users.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["suite_id"], ["suites.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("suite_id", "owner_id", "slot"),
    )
    op.create_index("ix_quota_claims_owner_id", "quota_claims", ["owner_id"], unique=False)
    op.create_index("ix_quota_claims_suite_id", "quota_claims", ["suite_id"], unique=False)
    # the submissions of the last day, each a claim, so the quota holds across the upgrade
    op.execute(
        """
        INSERT INTO quota_claims (suite_id, owner_id, slot, claimed_at)
        SELECT s.suite_id, s.owner_id,
               ROW_NUMBER() OVER (PARTITION BY s.suite_id, s.owner_id ORDER BY s.created_at) - 1,
               s.created_at
        FROM submissions s
        """
    )


def downgrade() -> None:
    op.drop_index("ix_quota_claims_suite_id", table_name="quota_claims")
    op.drop_index("ix_quota_claims_owner_id", table_name="quota_claims")
    op.drop_table("quota_claims")
