"""The record tables (SQLAlchemy Core). The schema itself is created by the Alembic migrations in
``jobs/migrations``; these definitions are what the store queries. Times are UTC ISO-8601 strings with
microseconds (a fixed width, so they sort and compare as text on every backend)."""
from __future__ import annotations

from sqlalchemy import (BigInteger, Boolean, Column, Float, ForeignKey, Index, Integer, MetaData, String, Table, Text,
                        UniqueConstraint)

metadata = MetaData()
TIME = String(40)

jobs = Table(
    "jobs", metadata,
    Column("id", String(40), primary_key=True),
    Column("owner", String(200), nullable=False),
    Column("status", String(16), nullable=False),
    Column("name", Text),
    Column("spec", Text, nullable=False),                 # the validated spec, JSON
    Column("progress_stage", Text, nullable=False),
    Column("progress_fraction", Float, nullable=False),
    Column("error_code", String(64)),
    Column("error_message", Text),
    Column("created_at", TIME, nullable=False),
    Column("started_at", TIME),
    Column("finished_at", TIME),
    Column("heartbeat_at", TIME),
    Column("attempts", Integer, nullable=False),
    Column("runner", String(300)),                        # host/pid of the process running it
    Column("outbox", String(8)),                          # Outbox: pending, sent, or NULL once started
    Column("sent_at", TIME),
    Column("chunks_of", Integer),
    Column("chunks_dispatched_at", TIME),
    Column("chunks_kind", String(16)),                    # jobs.chunks.ChunkKind (NULL: frf, before it existed)
    Column("joining", Boolean, nullable=False),
    Column("version", Integer, nullable=False),           # +1 at every write (long-poll change test)
    Column("expired_at", TIME),                           # retention: its result files deleted (jobs.retention)
    # the webhook (spec.notify) of a job that ended: pending (due at notify_due_at, taken by the delivery
    # holding notify_claim until then), delivered, or given_up; set in the transaction that ends the job
    Column("notify_state", String(12)),
    Column("notify_due_at", TIME),
    Column("notify_since", TIME),
    Column("notify_claim", String(40)),
    Index("ix_jobs_owner_created", "owner", "created_at", "id"),
    Index("ix_jobs_owner_status_created", "owner", "status", "created_at", "id"),
    Index("ix_jobs_status_heartbeat", "status", "heartbeat_at"),
    Index("ix_jobs_status_outbox_sent", "status", "outbox", "sent_at"),
    # retention: finished jobs not expired yet by finish time, expired ones by expiry time (range reads)
    Index("ix_jobs_expiry", "expired_at", "finished_at"),
    Index("ix_jobs_notify_due", "notify_state", "notify_due_at"),
)

# each delivery attempt of a job's webhook: its HTTP status, or the error that kept it from one
notifications = Table(
    "job_notifications", metadata,
    Column("job_id", String(40), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("attempt", Integer, primary_key=True),
    Column("at", TIME, nullable=False),
    Column("status_code", Integer),
    Column("error", Text),
)

chunks = Table(
    "job_chunks", metadata,
    Column("job_id", String(40), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("chunk", Integer, primary_key=True),
    Column("state", String(8), nullable=False),           # started | done
    Column("runner", String(300)),
)

attempts = Table(
    "job_attempts", metadata,
    Column("job_id", String(40), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("attempt", Integer, primary_key=True),
    Column("started_at", TIME, nullable=False),
    Column("ended_at", TIME),
    Column("outcome", String(32)),                        # a terminal status, or "requeued"
    Column("runner", String(300)),
)

matrices = Table(
    "matrices", metadata,
    Column("id", String(40), primary_key=True),
    Column("owner", String(200), nullable=False),
    Column("created_at", TIME, nullable=False),
    Column("bytes", BigInteger, nullable=False),
    Column("source_job", String(40)),
    Column("meta", Text, nullable=False),                 # the whole metadata, JSON
    Index("ix_matrices_owner_created", "owner", "created_at", "id"),
    Index("ix_matrices_source_job", "source_job"),
    Index("ix_matrices_created", "created_at"),           # retention: old matrices of every owner
)

# the uploaded matrices a job's spec references, while the job is live (rows go when it expires): a
# matrix with none is not in use (retention)
job_matrices = Table(
    "job_matrices", metadata,
    Column("job_id", String(40), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("matrix_id", String(40), primary_key=True),
    Index("ix_job_matrices_matrix", "matrix_id"),
)

idempotency = Table(
    "idempotency_keys", metadata,
    Column("owner", String(200), primary_key=True),
    Column("key_sha256", String(64), primary_key=True),
    Column("job_id", String(40), nullable=False),
    Column("spec_sha256", String(64), nullable=False),
    Column("created_at", TIME, nullable=False),
    UniqueConstraint("job_id", name="uq_idempotency_job"),
)

# jobs per (owner, status), kept in the transactions that change them: a listing's total and the active
# count under a concurrency limit read one or two rows, not every record of the owner
job_counts = Table(
    "job_counts", metadata,
    Column("owner", String(200), primary_key=True),
    Column("status", String(16), primary_key=True),
    Column("n", BigInteger, nullable=False),
)

# the reduced parts (Craig-Bampton models) an owner's jobs made, by reduction key (jobs.reductions): a later
# job of the same owner whose part has the same key uses the file instead of reducing again
reductions = Table(
    "reductions", metadata,
    Column("owner", String(200), primary_key=True),
    Column("key", String(64), primary_key=True),          # sha256 of the part's inputs and reduce settings
    Column("file", String(200), nullable=False),          # under reduced/ of the data directory
    Column("sha256", String(64), nullable=False),         # of the file, checked when it is read
    Column("bytes", BigInteger, nullable=False),
    Column("created_at", TIME, nullable=False),
    Column("used_at", TIME, nullable=False),              # made or last used by a job (retention)
    Column("source_job", String(40)),
    Index("ix_reductions_used", "used_at"),
)

# the reductions each live job made or used (rows go when it expires): a reduction with none is unused
job_reductions = Table(
    "job_reductions", metadata,
    Column("job_id", String(40), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("key", String(64), primary_key=True),
    Column("owner", String(200), nullable=False),
    Index("ix_job_reductions_owner_key", "owner", "key"),
)
