"""Retention: when a job's results expired, the matrices each job references, indexes for the sweep.

Revision ID: 0003
Revises: 0002
"""
import json
import re

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

_MATRIX_ID = re.compile(r"^mat_[0-9a-f]{32}$")


def _matrix_ids(node) -> set:
    """The ids of the {"id": ...} matrix references anywhere in a spec (what the store records for a new
    job; written out here so that this revision does not change with the store's code)."""
    found = set()
    if isinstance(node, dict):
        if isinstance(node.get("id"), str) and _MATRIX_ID.match(node["id"]):
            found.add(node["id"])
        for v in node.values():
            found |= _matrix_ids(v)
    elif isinstance(node, list):
        for v in node:
            found |= _matrix_ids(v)
    return found


def upgrade() -> None:
    with op.batch_alter_table("jobs") as b:
        b.add_column(sa.Column("expired_at", sa.String(40)))
    op.create_index("ix_jobs_expiry", "jobs", ["expired_at", "finished_at"])
    op.create_index("ix_matrices_created", "matrices", ["created_at"])
    refs = op.create_table(
        "job_matrices",
        sa.Column("job_id", sa.String(40), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("matrix_id", sa.String(40), primary_key=True))
    op.create_index("ix_job_matrices_matrix", "job_matrices", ["matrix_id"])
    # every job recorded so far is live (none has expired): its references keep its matrices; read in
    # pages of the primary key, so that a large table is never in memory at once
    conn, last = op.get_bind(), ""
    while True:
        page = conn.execute(sa.text("SELECT id, spec FROM jobs WHERE id > :last ORDER BY id LIMIT 1000"),
                            {"last": last}).all()
        if not page:
            break
        last, rows = page[-1][0], []
        for job_id, spec in page:
            try:
                ids = _matrix_ids(json.loads(spec))
            except ValueError:
                continue
            rows += [{"job_id": job_id, "matrix_id": m} for m in sorted(ids)]
        if rows:
            op.bulk_insert(refs, rows)


def downgrade() -> None:
    op.drop_index("ix_job_matrices_matrix", "job_matrices")
    op.drop_table("job_matrices")
    op.drop_index("ix_matrices_created", "matrices")
    op.drop_index("ix_jobs_expiry", "jobs")
    with op.batch_alter_table("jobs") as b:
        b.drop_column("expired_at")
