"""Jobs per (owner, status), so that a listing's total and the active count read a row, not the records.

Revision ID: 0002
Revises: 0001
"""
import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "job_counts",
        sa.Column("owner", sa.String(200), primary_key=True),
        sa.Column("status", sa.String(16), primary_key=True),
        sa.Column("n", sa.BigInteger, nullable=False))
    op.execute("INSERT INTO job_counts (owner, status, n) SELECT owner, status, count(*) FROM jobs "
               "GROUP BY owner, status")


def downgrade() -> None:
    op.drop_table("job_counts")
