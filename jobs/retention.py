"""Retention (``FREEFREE_RETENTION_DAYS`` = R): finished jobs lose their results, then their records, and
old matrices nobody uses are deleted. Plain functions over a :class:`~jobs.store.Store`; the API's sweeper
calls :func:`sweep`.

A sweep takes four steps, each one set-based statement over at most ``batch`` rows on an index, so that a
sweep is bounded and costs nothing for a record that is not due (however many finished jobs there are):

1. **results**: a job in a terminal status that finished more than R days ago is marked expired
   (``expired_at``, ``ix_jobs_expiry``), its matrix references are dropped (it no longer keeps them), and
   then its result files are deleted. Its record stays: the status says when it expired, a result request
   answers 410 Gone. A queued or running job never expires.
2. **matrices**: a matrix created more than R days ago that no live job references (``job_matrices``: the
   references of every job not expired yet) and that is not the output of a live job (``source_job``) is
   deleted, its record first, then its folder. The stored-bytes quota is the sum over the records, so it
   follows at once.
3. **reductions**: a kept reduction (:mod:`jobs.reductions`) last made or used more than R days ago that
   no live job uses (``job_reductions``: the uses of every job not expired yet) is deleted, its record
   first, then its file.
4. **records**: a job expired more than R days ago (so about 2R after it finished) is deleted with its
   idempotency key (no foreign key: deleted here), attempts and chunk states (``ON DELETE CASCADE``); the
   (owner, status) counts of the listing change in the same transaction.

Files go after the commit that removed or expired their records: a crash between the two leaves files
that nobody reads (an expired job's result is never served), and step 4 deletes a job's result files again.
Several API processes may sweep the same store: a row is changed by one of them.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

from sqlalchemy import Delete, Select, Update, delete, exists, select, update

from jobs import tables as t
from jobs.clock import Clock, now, shift
from jobs.reductions import Reductions, deleting_unused
from jobs.status import TERMINAL
from jobs.store import Store, _count

log = logging.getLogger("freefree.retention")

DAY = 86400.0
BATCH = 500          # rows per step and sweep (a sweep every 30 s: 1.4 million a day)


@dataclass
class Swept:
    """What one sweep did: the ids of the jobs expired and deleted, and of the matrices deleted."""
    expired: list[str] = field(default_factory=list)
    matrices: list[str] = field(default_factory=list)
    deleted: list[str] = field(default_factory=list)
    reductions: list[str] = field(default_factory=list)      # the files of the kept reductions deleted

    def __bool__(self) -> bool:
        return bool(self.expired or self.matrices or self.deleted or self.reductions)


def _locked(q: Select) -> Select:
    """``q`` taking its rows' locks, skipping those another sweeper holds (PostgreSQL; SQLite has one writer
    at a time): two API processes sweeping together split the rows instead of changing them twice."""
    return q.with_for_update(skip_locked=True)


def due_results(cutoff: str, batch: int = BATCH) -> Select:
    """Finished jobs not expired yet that finished before ``cutoff``, oldest first."""
    j = t.jobs.alias("due")
    return _locked(select(j.c.id).where(j.c.expired_at.is_(None), j.c.finished_at < cutoff,
                                        j.c.status.in_(TERMINAL)).order_by(j.c.finished_at).limit(batch))


def due_records(cutoff: str, batch: int = BATCH) -> Select:
    """Jobs expired before ``cutoff``, first expired first."""
    j = t.jobs.alias("due")
    return _locked(select(j.c.id).where(j.c.expired_at < cutoff).order_by(j.c.expired_at).limit(batch))


def due_matrices(cutoff: str, batch: int = BATCH) -> Select:
    """Matrices created before ``cutoff`` that no live job references or produced, oldest first."""
    m = t.matrices.alias("due")
    used = exists().where(t.job_matrices.c.matrix_id == m.c.id)
    made_by_live = exists().where(t.jobs.c.id == m.c.source_job, t.jobs.c.expired_at.is_(None))
    return _locked(select(m.c.id).where(m.c.created_at < cutoff, ~used, ~made_by_live)
                   .order_by(m.c.created_at).limit(batch))


# The statements of the steps (the tests read their plans). The row a statement changes is found by
# its primary key from the ids its subquery selects on the step's index: no condition besides the ids, which
# the planner could take for a way in (``expired_at IS NULL`` is every live job).
def expiring(cutoff: str, at: str, batch: int = BATCH) -> Update:
    c = t.jobs.c
    return (update(t.jobs).where(c.id.in_(due_results(cutoff, batch)))
            .values(expired_at=at, version=c.version + 1).returning(c.id, c.chunks_of))


def deleting_matrices(cutoff: str, batch: int = BATCH) -> Delete:
    return delete(t.matrices).where(t.matrices.c.id.in_(due_matrices(cutoff, batch))).returning(t.matrices.c.id)


def deleting_records(cutoff: str, batch: int = BATCH) -> Delete:
    c = t.jobs.c
    return delete(t.jobs).where(c.id.in_(due_records(cutoff, batch))).returning(c.id, c.owner, c.status, c.chunks_of)


def expire_results(store: Store, cutoff: str, *, at: str, batch: int = BATCH) -> list[str]:
    """Step 1: mark expired (at ``at``) the jobs that finished before ``cutoff``, drop their matrix
    references and their uses of kept reductions, delete their result files; return their ids."""
    with store.db.writing() as conn:
        rows = conn.execute(expiring(cutoff, at, batch)).all()
        if rows:
            conn.execute(delete(t.job_matrices).where(t.job_matrices.c.job_id.in_([r.id for r in rows])))
            conn.execute(delete(t.job_reductions).where(t.job_reductions.c.job_id.in_([r.id for r in rows])))
    for r in rows:
        store.remove_result_files(r.id, r.chunks_of)
    return [r.id for r in rows]


def delete_matrices(store: Store, cutoff: str, *, batch: int = BATCH) -> list[str]:
    """Step 2: delete the matrices created before ``cutoff`` that no live job uses; return their ids."""
    with store.db.writing() as conn:
        ids = list(conn.execute(deleting_matrices(cutoff, batch)).scalars())
    for mid in ids:
        store.remove_matrix_files(mid)
    return ids


def delete_reductions(store: Store, cutoff: str, *, batch: int = BATCH) -> list[str]:
    """Step 3: delete the kept reductions last used before ``cutoff`` that no live job uses; their files."""
    kept = Reductions(store)
    with store.db.writing() as conn:
        files = list(conn.execute(deleting_unused(cutoff, batch)).scalars())
    kept.remove_files(files)
    return files


def delete_records(store: Store, cutoff: str, *, batch: int = BATCH) -> list[str]:
    """Step 4: delete the jobs expired before ``cutoff`` with their idempotency keys (their attempts, chunk
    states and references by cascade) and count them out of the listing; return their ids."""
    with store.db.writing() as conn:
        rows = conn.execute(deleting_records(cutoff, batch)).all()
        if rows:
            conn.execute(delete(t.idempotency).where(t.idempotency.c.job_id.in_([r.id for r in rows])))
            deltas: dict[tuple[str, str], int] = {}
            for r in rows:
                deltas[(r.owner, r.status)] = deltas.get((r.owner, r.status), 0) - 1
            _count(conn, deltas)
    for r in rows:
        store.remove_result_files(r.id, r.chunks_of)
    return [r.id for r in rows]


def sweep(store: Store, days: float | None, *, clock: Clock = now, batch: int = BATCH) -> Swept:
    """One retention sweep with a period of ``days`` (None: retention is off, nothing is read); each step
    handles at most ``batch`` rows, the rest waits for the next sweep."""
    done = Swept()
    if not days:
        return done
    at = clock()
    cutoff = shift(at, -days * DAY)
    done.expired = expire_results(store, cutoff, at=at, batch=batch)
    done.matrices = delete_matrices(store, cutoff, batch=batch)
    done.reductions = delete_reductions(store, cutoff, batch=batch)
    done.deleted = delete_records(store, cutoff, batch=batch)
    if done:
        log.info("retention (%g days): %d jobs expired, %d matrices, %d kept reductions and %d job records "
                 "deleted", days, len(done.expired), len(done.matrices), len(done.reductions), len(done.deleted))
    return done
