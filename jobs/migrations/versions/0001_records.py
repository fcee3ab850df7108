"""The job records in SQL: jobs, their chunks and attempts, matrices (metadata), idempotency keys.

Revision ID: 0001
Revises:
"""
import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

T = sa.String(40)


def upgrade() -> None:
    op.create_table(
        "jobs",
        sa.Column("id", sa.String(40), primary_key=True),
        sa.Column("owner", sa.String(200), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("name", sa.Text),
        sa.Column("spec", sa.Text, nullable=False),
        sa.Column("progress_stage", sa.Text, nullable=False),
        sa.Column("progress_fraction", sa.Float, nullable=False),
        sa.Column("error_code", sa.String(64)),
        sa.Column("error_message", sa.Text),
        sa.Column("created_at", T, nullable=False),
        sa.Column("started_at", T),
        sa.Column("finished_at", T),
        sa.Column("heartbeat_at", T),
        sa.Column("attempts", sa.Integer, nullable=False),
        sa.Column("runner", sa.String(300)),
        sa.Column("outbox", sa.String(8)),
        sa.Column("sent_at", T),
        sa.Column("chunks_of", sa.Integer),
        sa.Column("chunks_dispatched_at", T),
        sa.Column("joining", sa.Boolean, nullable=False),
        sa.Column("version", sa.Integer, nullable=False))
    op.create_index("ix_jobs_owner_created", "jobs", ["owner", "created_at", "id"])
    op.create_index("ix_jobs_owner_status_created", "jobs", ["owner", "status", "created_at", "id"])
    op.create_index("ix_jobs_status_heartbeat", "jobs", ["status", "heartbeat_at"])
    op.create_index("ix_jobs_status_outbox_sent", "jobs", ["status", "outbox", "sent_at"])
    op.create_table(
        "job_chunks",
        sa.Column("job_id", sa.String(40), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("chunk", sa.Integer, primary_key=True),
        sa.Column("state", sa.String(8), nullable=False),
        sa.Column("runner", sa.String(300)))
    op.create_table(
        "job_attempts",
        sa.Column("job_id", sa.String(40), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("attempt", sa.Integer, primary_key=True),
        sa.Column("started_at", T, nullable=False),
        sa.Column("ended_at", T),
        sa.Column("outcome", sa.String(32)),
        sa.Column("runner", sa.String(300)))
    op.create_table(
        "matrices",
        sa.Column("id", sa.String(40), primary_key=True),
        sa.Column("owner", sa.String(200), nullable=False),
        sa.Column("created_at", T, nullable=False),
        sa.Column("bytes", sa.BigInteger, nullable=False),
        sa.Column("source_job", sa.String(40)),
        sa.Column("meta", sa.Text, nullable=False))
    op.create_index("ix_matrices_owner_created", "matrices", ["owner", "created_at", "id"])
    op.create_index("ix_matrices_source_job", "matrices", ["source_job"])
    op.create_table(
        "idempotency_keys",
        sa.Column("owner", sa.String(200), primary_key=True),
        sa.Column("key_sha256", sa.String(64), primary_key=True),
        sa.Column("job_id", sa.String(40), nullable=False),
        sa.Column("spec_sha256", sa.String(64), nullable=False),
        sa.Column("created_at", T, nullable=False),
        sa.UniqueConstraint("job_id", name="uq_idempotency_job"))


def downgrade() -> None:
    for table in ("idempotency_keys", "matrices", "job_attempts", "job_chunks", "jobs"):
        op.drop_table(table)
