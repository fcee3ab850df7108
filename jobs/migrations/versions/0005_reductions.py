"""Reductions: the reduced parts kept per (owner, key), the jobs that use each, and which kind of chunks a
job's tasks are (frequency-response chunks or one reduction per part).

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
    with op.batch_alter_table("jobs") as b:
        b.add_column(sa.Column("chunks_kind", sa.String(16)))
    op.create_table(
        "reductions",
        sa.Column("owner", sa.String(200), primary_key=True),
        sa.Column("key", sa.String(64), primary_key=True),
        sa.Column("file", sa.String(200), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("bytes", sa.BigInteger, nullable=False),
        sa.Column("created_at", sa.String(40), nullable=False),
        sa.Column("used_at", sa.String(40), nullable=False),
        sa.Column("source_job", sa.String(40)))
    op.create_index("ix_reductions_used", "reductions", ["used_at"])
    op.create_table(
        "job_reductions",
        sa.Column("job_id", sa.String(40), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("key", sa.String(64), primary_key=True),
        sa.Column("owner", sa.String(200), nullable=False))
    op.create_index("ix_job_reductions_owner_key", "job_reductions", ["owner", "key"])


def downgrade() -> None:
    op.drop_index("ix_job_reductions_owner_key", "job_reductions")
    op.drop_table("job_reductions")
    op.drop_index("ix_reductions_used", "reductions")
    op.drop_table("reductions")
    with op.batch_alter_table("jobs") as b:
        b.drop_column("chunks_kind")
