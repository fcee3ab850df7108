"""Webhooks: the pending notification of a job that ended (set in the transaction that ends it) and each
delivery attempt.

Revision ID: 0004
Revises: 0003
"""
import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as b:
        b.add_column(sa.Column("notify_state", sa.String(12)))
        b.add_column(sa.Column("notify_due_at", sa.String(40)))
        b.add_column(sa.Column("notify_since", sa.String(40)))
        b.add_column(sa.Column("notify_claim", sa.String(40)))
    op.create_index("ix_jobs_notify_due", "jobs", ["notify_state", "notify_due_at"])
    op.create_table(
        "job_notifications",
        sa.Column("job_id", sa.String(40), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("attempt", sa.Integer, primary_key=True),
        sa.Column("at", sa.String(40), nullable=False),
        sa.Column("status_code", sa.Integer),
        sa.Column("error", sa.Text))


def downgrade() -> None:
    op.drop_table("job_notifications")
    op.drop_index("ix_jobs_notify_due", "jobs")
    with op.batch_alter_table("jobs") as b:
        for c in ("notify_claim", "notify_since", "notify_due_at", "notify_state"):
            b.drop_column(c)
