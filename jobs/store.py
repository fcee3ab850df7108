"""freefree's store: job records in SQL (:mod:`jobs.db`), matrix and result bytes as files.

Layout under the data directory::

    freefree.sqlite               the records (default; FREEFREE_DATABASE_URL may name PostgreSQL instead)
    matrices/<id>/<name>.<ext>    a matrix (the upload itself, or one matrix extracted from an OP4 file)
    results/<id>.json             result JSON of a succeeded job (and the partial results of chunks)
    results/<id>.shapes/case<i>.bin  the mode-shape download of its case i (eigen.shapes)
    uploads/                      partial uploads (same file system, so finished ones move by rename)

A job record reads as a dict (the keys of the former JSON record, plus ``chunks`` and ``runner``). Every
change of a record is one transaction that reads the row with the database's write lock and writes it
back when the change's condition on the status and attempt holds (:meth:`Store.change_job`), so a
redelivered task, a cancel racing a finish, two reapers or two submissions with one Idempotency-Key end in
one consistent record. Unknown or malformed ids read as None. The result files: :mod:`jobs.files`.
"""
from __future__ import annotations

import hashlib
import json
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Optional

from sqlalchemy import delete, func, insert, or_, select, text, update
from sqlalchemy.engine import Connection
from sqlalchemy.exc import IntegrityError

from jobs import tables as t
from jobs.beat import BEAT_SQL
from jobs.clock import ago, now, parse_time, shift
from jobs.db import Database, database, default_url
from jobs.files import ID_RE, ResultFiles, atomic_write_bytes, atomic_write_json, new_id, valid_id
from jobs.matrix_records import MatrixRecords
from jobs.paging import Cursor
from jobs.status import ACTIVE, TERMINAL, JobStatus, Outbox

__all__ = ["ACTIVE", "TERMINAL", "ID_RE", "Store", "now", "ago", "parse_time", "new_id", "valid_id",
           "atomic_write_bytes", "atomic_write_json", "Change", "Changed", "ChunkDone", "Claim", "chunk_progress"]



# -- record <-> row ---------------------------------------------------------------------------------
_PLAIN = ("id", "owner", "status", "name", "created_at", "started_at", "finished_at", "heartbeat_at",
          "attempts", "runner", "outbox", "sent_at", "expired_at",
          "notify_state", "notify_due_at", "notify_since", "notify_claim")
NOTIFY_PENDING, NOTIFY_DELIVERED, NOTIFY_GIVEN_UP = "pending", "delivered", "given_up"


def _record(row, chunk_rows: Iterable) -> dict:
    """The job record dict of a ``jobs`` row and its ``job_chunks`` rows."""
    rec = {k: row._mapping[k] for k in _PLAIN}
    rec["spec"] = json.loads(row.spec)
    rec["progress"] = {"stage": row.progress_stage, "fraction": float(row.progress_fraction)}
    rec["error"] = {"code": row.error_code, "message": row.error_message} if row.error_code else None
    if row.chunks_of is not None:
        done, started = [], []
        for c in chunk_rows:
            started.append(c.chunk)
            if c.state == "done":
                done.append(c.chunk)
        rec["chunks"] = {"of": row.chunks_of, "done": sorted(done), "started": sorted(started),
                         "dispatched_at": row.chunks_dispatched_at, "kind": row.chunks_kind or "frf"}
    rec["joining"] = bool(row.joining)
    return rec


def _notifications(conn: Connection, jid: str) -> list[dict]:
    """The delivery attempts of a job's webhook, first first."""
    c = t.notifications.c
    return [{"attempt": r.attempt, "at": r.at, "status_code": r.status_code, "error": r.error}
            for r in conn.execute(select(t.notifications).where(c.job_id == jid).order_by(c.attempt))]


def _arm_notification(old: dict, new: dict) -> None:
    """A job whose spec names ``notify`` and that ends now owes its webhook: pending, due at once. Set in
    the write that ends the job, so that a crash after the commit cannot lose it."""
    if old["status"] not in TERMINAL and new["status"] in TERMINAL and (new.get("spec") or {}).get("notify"):
        t0 = now()
        new.update(notify_state=NOTIFY_PENDING, notify_due_at=t0, notify_since=t0, notify_claim=None)


def _row(rec: dict) -> dict:
    """The ``jobs`` columns of a record dict (chunk states go to their own table)."""
    err = rec.get("error") or {}
    progress = rec.get("progress") or {"stage": "queued", "fraction": 0.0}
    chunks = rec.get("chunks") or None
    return {**{k: rec.get(k) for k in _PLAIN if k != "id"},
            "attempts": int(rec.get("attempts") or 0), "spec": json.dumps(rec["spec"], allow_nan=False),
            "progress_stage": str(progress["stage"]), "progress_fraction": float(progress["fraction"]),
            "error_code": err.get("code"), "error_message": err.get("message"),
            "chunks_of": int(chunks["of"]) if chunks and "of" in chunks else None,
            "chunks_dispatched_at": chunks.get("dispatched_at") if chunks else None,
            "chunks_kind": chunks.get("kind", "frf") if chunks else None,
            "joining": bool(rec.get("joining"))}


def new_record(owner: str, spec: dict, job_id: str) -> dict:
    return {"id": job_id, "owner": owner, "status": JobStatus.QUEUED.value,
            "progress": {"stage": "queued", "fraction": 0.0}, "error": None, "created_at": now(),
            "started_at": None, "finished_at": None, "heartbeat_at": None, "attempts": 0,
            "name": spec.get("name"), "spec": spec, "runner": None, "outbox": Outbox.PENDING.value,
            "sent_at": None, "joining": False, "expired_at": None}


def spec_matrix_ids(node: Any) -> set[str]:
    """The ids of the uploaded matrices a spec references: every ``{"id": "mat_..."}`` in it."""
    if isinstance(node, list):
        return set().union(*map(spec_matrix_ids, node)) if node else set()
    if not isinstance(node, dict):
        return set()
    own = {node["id"]} if isinstance(node.get("id"), str) and valid_id(node["id"], "mat") else set()
    return own.union(*map(spec_matrix_ids, node.values()))


def _insert_references(conn: Connection, recs: Iterable[dict]) -> None:
    """Record the matrices the jobs ``recs`` reference (a live job's matrices are kept by retention)."""
    rows = [{"job_id": r["id"], "matrix_id": m} for r in recs for m in sorted(spec_matrix_ids(r["spec"]))]
    if rows:
        conn.execute(insert(t.job_matrices), rows)


@dataclass(frozen=True)
class Change:
    """One conditional change of a job record: the fields in ``values`` are set only while the record's
    status is one of ``when``, (if given) its attempt count still equals ``attempt`` and the fields named in
    ``expect`` still hold what the change was decided on. Applied in one
    transaction under the row's write lock (:meth:`Store.change_job`), so of two racing changes (a cancel
    and a finish, two reapers, a redelivery and its original) exactly the first applies."""
    when: tuple[str, ...]
    values: dict
    attempt: Optional[int] = None
    expect: tuple[tuple[str, Any], ...] = ()     # further fields that must still hold these values

    def applies_to(self, rec: dict) -> bool:
        return rec["status"] in self.when and \
            (self.attempt is None or int(rec.get("attempts") or 0) == self.attempt) and \
            all(rec.get(k) == v for k, v in self.expect)


@dataclass(frozen=True)
class Changed:
    """The outcome of :meth:`Store.change_job`: the record as it now stands (None: no such job) and
    whether the change applied."""
    record: Optional[dict]
    applied: bool


@dataclass(frozen=True)
class ChunkDone:
    """A chunk recorded as done: the job record, and whether this chunk completed the set (it joins)."""
    record: Optional[dict]
    last: bool


CHUNK_STAGES = {"frf": "frequency response: {done} of {n} chunks", "reductions": "reductions: {done} of {n} parts",
                "cases": "cases: {done} of {n} tasks"}


def chunk_progress(done: int, n: int, kind: str = "frf") -> dict:
    """The progress of a job split into ``n`` chunks of ``kind`` (:class:`jobs.chunks.ChunkKind`)."""
    return {"stage": CHUNK_STAGES[kind].format(done=done, n=n), "fraction": done / n}


@dataclass(frozen=True)
class Claim:
    """What a delivered chunk message may do: ``run`` it (first start, or its earlier runner died) or
    not (done, started by a live runner, or the job is no longer running); ``record`` as it now stands."""
    run: bool
    record: Optional[dict]
    retaken: bool = False


def runner_dead(runner: Optional[str], host: str) -> bool:
    """True when ``runner`` ("host/pid") ran on this host and that process is gone (a killed pool child).
    A runner on another host is never declared dead here: its heartbeat decides (the stale sweep)."""
    if not runner:
        return False
    where, _, pid = runner.rpartition("/")
    if where != host or not pid.isdigit():
        return False
    try:
        state = Path(f"/proc/{int(pid)}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state in ("Z", "X")


class Store(MatrixRecords, ResultFiles):
    """Records in the database at ``database_url`` (default: SQLite file in ``data_dir``), bytes in files
    under ``data_dir``: the job records here, the matrices' (:class:`jobs.matrix_records.MatrixRecords`)
    and the result files (:class:`jobs.files.ResultFiles`) in their mixins."""

    def __init__(self, data_dir: str | os.PathLike, database_url: Optional[str] = None, *, migrate: bool = True):
        self.root = Path(data_dir).resolve()
        self.matrices = self.root / "matrices"
        self.results = self.root / "results"
        self.uploads = self.root / "uploads"
        for d in (self.matrices, self.results, self.uploads):
            d.mkdir(parents=True, exist_ok=True)
        self.database_url = database_url or default_url(self.root)
        self.db: Database = database(self.database_url, migrated=migrate)

    # -- health ----------------------------------------------------------------------------------
    def check(self) -> None:
        """Raise if the store cannot be written (the data directory) or read (the database)."""
        atomic_write_bytes(self.root / ".readyz", now().encode())
        with self.db.reading() as conn:
            conn.execute(select(func.count()).select_from(t.jobs).where(t.jobs.c.id == "")).scalar()

    # -- jobs ------------------------------------------------------------------------------------
    def _read(self, conn: Connection, jid: str, *, lock: bool = False) -> Optional[dict]:
        q = select(t.jobs).where(t.jobs.c.id == jid)
        row = conn.execute(q.with_for_update() if lock else q).first()
        if row is None:
            return None
        chunk_rows = conn.execute(select(t.chunks).where(t.chunks.c.job_id == jid)).all() \
            if row.chunks_of is not None else ()
        rec = _record(row, chunk_rows)
        rec["notifications"] = _notifications(conn, jid) if row.notify_state is not None else []
        return rec

    def _write(self, conn: Connection, old: dict, new: dict) -> None:
        """Write ``new`` over ``old`` (read in this transaction): the row, its chunk states, attempts and
        the owner's counts; a job that ends owes its webhook from this write on (``new`` says so)."""
        _arm_notification(old, new)
        conn.execute(update(t.jobs).where(t.jobs.c.id == old["id"])
                     .values(**_row(new), version=t.jobs.c.version + 1))
        if old["status"] != new["status"]:
            _count(conn, {(old["owner"], old["status"]): -1, (new["owner"], new["status"]): 1})
        if (old.get("chunks") or None) != (new.get("chunks") or None):
            self._write_chunks(conn, new)
        self._write_attempts(conn, old, new)

    @staticmethod
    def _write_chunks(conn: Connection, rec: dict) -> None:
        jid, chunks = rec["id"], rec.get("chunks") or {}
        done, started = set(chunks.get("done", [])), set(chunks.get("started", []))
        have = {r.chunk: r.state for r in conn.execute(select(t.chunks).where(t.chunks.c.job_id == jid))}
        want = {i: ("done" if i in done else "started") for i in done | started}
        gone = [i for i in have if i not in want]
        if gone:
            conn.execute(delete(t.chunks).where(t.chunks.c.job_id == jid, t.chunks.c.chunk.in_(gone)))
        for i, state in want.items():
            if i not in have:
                conn.execute(insert(t.chunks).values(job_id=jid, chunk=int(i), state=state))
            elif have[i] != state:
                conn.execute(update(t.chunks).where(t.chunks.c.job_id == jid, t.chunks.c.chunk == i)
                             .values(state=state))

    @staticmethod
    def _write_attempts(conn: Connection, old: dict, new: dict) -> None:
        """A start (attempts up) opens an attempt row; leaving ``running`` closes the latest."""
        n_old, n_new = int(old.get("attempts") or 0), int(new.get("attempts") or 0)
        if n_new > n_old:
            conn.execute(insert(t.attempts).values(job_id=new["id"], attempt=n_new,
                                                   started_at=new.get("started_at") or now(),
                                                   runner=new.get("runner")))
        if old["status"] == JobStatus.RUNNING.value and new["status"] != JobStatus.RUNNING.value and n_new:
            outcome = "requeued" if new["status"] == JobStatus.QUEUED.value else new["status"]
            conn.execute(update(t.attempts).where(t.attempts.c.job_id == new["id"], t.attempts.c.attempt == n_new,
                                                  t.attempts.c.ended_at.is_(None))
                         .values(ended_at=now(), outcome=outcome))

    def create_job(self, owner: str, spec: dict, job_id: Optional[str] = None) -> dict:
        """A new queued job record; see :meth:`create_job_once` for an id that another request may create."""
        rec, _ = self.create_job_once(owner, spec, job_id or new_id("job"))
        return rec

    def create_job_once(self, owner: str, spec: dict, job_id: str, *,
                        idempotency: Optional[tuple[str, str]] = None) -> tuple[dict, bool]:
        """Create the record of ``job_id`` (queued, its message pending in the outbox) unless it exists:
        (record, created). With ``idempotency`` = (key, spec sha256) the key is bound to the job in the same
        transaction; a key bound already returns that binding's job (see :meth:`idempotent_job`)."""
        rec = new_record(owner, spec, job_id)
        try:
            with self.db.writing() as conn:
                conn.execute(insert(t.jobs).values(id=job_id, **_row(rec), version=1))
                _insert_references(conn, [rec])
                _count(conn, {(owner, rec["status"]): 1})
                if idempotency is not None:
                    key, spec_hash = idempotency
                    conn.execute(insert(t.idempotency).values(owner=owner, key_sha256=_key_hash(owner, key),
                                                              job_id=job_id, spec_sha256=spec_hash,
                                                              created_at=rec["created_at"]))
        except IntegrityError:
            return self.get_job(job_id), False
        return rec, True

    def import_jobs(self, records: Iterable[dict]) -> int:
        """Insert whole job records (a migration, a benchmark) in one transaction, skipping ids recorded
        already; return how many were inserted."""
        recs = list(records)
        if not recs:
            return 0
        with self.db.writing() as conn:
            have = set(conn.execute(select(t.jobs.c.id).where(t.jobs.c.id.in_([r["id"] for r in recs])))
                       .scalars())
            fresh = [r for r in recs if r["id"] not in have]
            if fresh:
                conn.execute(insert(t.jobs), [{"id": r["id"], **_row(r), "version": 1} for r in fresh])
                _insert_references(conn, [r for r in fresh if not r.get("expired_at")])
                for r in fresh:
                    if r.get("chunks"):
                        self._write_chunks(conn, r)
                deltas: dict[tuple[str, str], int] = {}
                for r in fresh:
                    deltas[(r["owner"], r["status"])] = deltas.get((r["owner"], r["status"]), 0) + 1
                _count(conn, deltas)
        return len(fresh)

    def job_version(self, jid: str) -> Optional[int]:
        """Changes whenever the job record is rewritten (one indexed read); None for an unknown id."""
        if not valid_id(jid, "job"):
            return None
        with self.db.reading() as conn:
            return conn.execute(select(t.jobs.c.version).where(t.jobs.c.id == jid)).scalar()

    def get_job(self, jid: str) -> Optional[dict]:
        if not valid_id(jid, "job"):
            return None
        with self.db.reading() as conn:
            return self._read(conn, jid)

    def change_job(self, jid: str, change: Change) -> Changed:
        """Apply ``change`` if its condition holds on the record as it is now (read with the write lock):
        one transaction that also keeps the owner's counts, the chunk states and the attempts in step."""
        if not valid_id(jid, "job"):
            return Changed(None, False)
        with self.db.writing() as conn:
            old = self._read(conn, jid, lock=True)
            if old is None or not change.applies_to(old):
                return Changed(old, False)
            new = {**old, **change.values}
            if new != old:
                self._write(conn, old, new)
            return Changed(new, True)

    def update_job(self, jid: str, fn: Callable[[dict], Optional[dict]]) -> Optional[dict]:
        """One transaction: read the record with the write lock, ``fn(record)`` edits a copy in place (or
        returns a new one), write it back; return the stored record, or None for an unknown id. The
        lifecycle uses :meth:`change_job`; this is for migrations and for tests that set up a state."""
        if not valid_id(jid, "job"):
            return None
        with self.db.writing() as conn:
            old = self._read(conn, jid, lock=True)
            if old is None:
                return None
            rec = json.loads(json.dumps(old))
            new = fn(rec)
            rec = rec if new is None else new
            if rec != old:
                self._write(conn, old, rec)
            return rec

    def beat(self, jid: str) -> Optional[str]:
        """Renew a running job's heartbeat (one conditional UPDATE); return its status (None: unknown)."""
        if not valid_id(jid, "job"):
            return None
        with self.db.writing() as conn:
            n = conn.execute(text(BEAT_SQL.format(now=":now", id=":id")), {"now": now(), "id": jid}).rowcount
            if n:
                return JobStatus.RUNNING.value
            return conn.execute(select(t.jobs.c.status).where(t.jobs.c.id == jid)).scalar()

    def mark_sent(self, jid: str) -> None:
        """The job's message reached the broker: the outbox entry is sent (if the job still waits)."""
        with self.db.writing() as conn:
            conn.execute(update(t.jobs).where(t.jobs.c.id == jid, t.jobs.c.outbox.is_not(None))
                         .values(outbox=Outbox.SENT.value, sent_at=now()))

    def outbox_due(self, pending_after: float, resend_after: float, limit: int = 500) -> list[str]:
        """Queued jobs whose message must be sent (again): pending for ``pending_after`` seconds (the
        process that recorded it died before sending), or sent ``resend_after`` seconds ago and never
        started (the broker lost it)."""
        c = t.jobs.c
        q = (select(c.id).where(c.status == JobStatus.QUEUED.value, or_(
            (c.outbox == Outbox.PENDING.value) & (c.created_at < ago(pending_after)),
            (c.outbox == Outbox.PENDING.value) & (c.sent_at < ago(pending_after)),
            (c.outbox == Outbox.SENT.value) & (c.sent_at < ago(resend_after))))
             .order_by(c.created_at).limit(limit))
        with self.db.reading() as conn:
            return list(conn.execute(q).scalars())

    # -- webhooks (jobs.webhooks) -------------------------------------------------------------------
    def notifications_due(self, limit: int = 100) -> list[str]:
        """Jobs whose webhook is pending and due (never tried, a retry whose backoff passed, or a claim whose
        deliverer died), oldest due first."""
        c = t.jobs.c
        with self.db.reading() as conn:
            return list(conn.execute(select(c.id).where(c.notify_state == NOTIFY_PENDING, c.notify_due_at <= now())
                                     .order_by(c.notify_due_at).limit(limit)).scalars())

    def claim_notification(self, jid: str, lease_seconds: float) -> Optional[str]:
        """Take the job's due webhook for one delivery (a conditional UPDATE: of two sweepers exactly one
        gets it): a token, or None when it is not due or another took it. The claim lasts ``lease_seconds``
        (longer than a delivery can take); a deliverer that died leaves it due again after that."""
        token, c = uuid.uuid4().hex, t.jobs.c
        with self.db.writing() as conn:
            t0 = now()
            n = conn.execute(update(t.jobs).where(c.id == jid, c.notify_state == NOTIFY_PENDING,
                                                  c.notify_due_at <= t0)
                             .values(notify_claim=token, notify_due_at=shift(t0, lease_seconds))).rowcount
        return token if n == 1 else None

    def record_notification(self, jid: str, token: str, *, status_code: Optional[int], error: Optional[str],
                            delivered: bool, retry_at: Optional[str]) -> Optional[int]:
        """Record one delivery attempt of the claim ``token``: delivered, due again at ``retry_at``, or (neither)
        given up. Return the attempt's number; None when the claim was lost (nothing recorded)."""
        c = t.jobs.c
        with self.db.writing() as conn:
            held = conn.execute(select(c.notify_claim).where(c.id == jid).with_for_update()).scalar()
            if held != token:
                return None
            n = int(conn.execute(select(func.coalesce(func.max(t.notifications.c.attempt), 0))
                                 .where(t.notifications.c.job_id == jid)).scalar()) + 1
            conn.execute(insert(t.notifications).values(job_id=jid, attempt=n, at=now(), status_code=status_code,
                                                        error=error))
            state = NOTIFY_DELIVERED if delivered else NOTIFY_PENDING if retry_at else NOTIFY_GIVEN_UP
            conn.execute(update(t.jobs).where(c.id == jid, c.notify_claim == token).values(
                notify_state=state, notify_due_at=retry_at if state == NOTIFY_PENDING else None,
                notify_claim=None, version=c.version + 1))
            return n

    def running_jobs(self) -> list[dict]:
        """Every running job (the sweeper's work; the status index: finished jobs cost nothing)."""
        with self.db.reading() as conn:
            ids = conn.execute(select(t.jobs.c.id).where(t.jobs.c.status == JobStatus.RUNNING.value)).scalars().all()
            return [r for r in (self._read(conn, jid) for jid in ids) if r is not None]

    def claim_chunk(self, jid: str, chunk: int, runner: str, host: str) -> Claim:
        """A delivered chunk message takes chunk ``chunk`` of a running chunked job: a first start, or a
        redelivery whose earlier runner died on this host (run again at once); a chunk done, or started by
        a runner that may be alive, is not run twice. A chunk the job's chunks (of its current stage) do not
        hold is not run (a message of a stage that has ended)."""
        with self.db.writing() as conn:
            rec = self._read(conn, jid, lock=True)
            if rec is None or rec["status"] != JobStatus.RUNNING.value or not rec.get("chunks") \
                    or not 0 <= chunk < int(rec["chunks"]["of"]):
                return Claim(False, rec)
            row = conn.execute(select(t.chunks).where(t.chunks.c.job_id == jid, t.chunks.c.chunk == chunk)).first()
            retaken = row is not None and row.state == "started" and runner_dead(row.runner, host)
            if row is not None and not retaken:
                return Claim(False, rec)
            if row is None:
                conn.execute(insert(t.chunks).values(job_id=jid, chunk=int(chunk), state="started", runner=runner))
            else:
                conn.execute(update(t.chunks).where(t.chunks.c.job_id == jid, t.chunks.c.chunk == chunk)
                             .values(runner=runner))
            conn.execute(update(t.jobs).where(t.jobs.c.id == jid).values(heartbeat_at=now(),
                                                                          version=t.jobs.c.version + 1))
            return Claim(True, self._read(conn, jid), retaken)

    def finish_chunk(self, jid: str, chunk: int, kind: str) -> ChunkDone:
        """Mark chunk ``chunk`` of the job's chunks of ``kind`` done (its partial result is stored); the
        chunk that completes a running job's set also takes the join (``joining``), so exactly one chunk
        joins. A chunk of a stage the job has left (its chunks are of another kind now) marks nothing."""
        with self.db.writing() as conn:
            old = self._read(conn, jid, lock=True)
            if old is None:
                return ChunkDone(None, False)
            chunks = old.get("chunks") or {}
            if chunks.get("kind", "frf") != kind or not 0 <= chunk < int(chunks.get("of", 0)):
                return ChunkDone(old, False)
            n = int(chunks["of"])
            done = sorted(set(chunks.get("done", [])) | {int(chunk)})
            new = {**old, "chunks": {**chunks, "done": done,
                                     "started": sorted(set(chunks.get("started", [])) | {int(chunk)})}}
            running = old["status"] == JobStatus.RUNNING.value
            last = running and len(done) == n and not old.get("joining")
            if last:
                new["joining"] = True
            if running:
                new["progress"] = chunk_progress(len(done), n, chunks.get("kind", "frf"))
            self._write(conn, old, new)
            return ChunkDone(new, last)

    def iter_jobs(self, owner: Optional[str] = None) -> Iterator[dict]:
        q = select(t.jobs.c.id).order_by(t.jobs.c.created_at)
        if owner is not None:
            q = q.where(t.jobs.c.owner == owner)
        with self.db.reading() as conn:
            ids = conn.execute(q).scalars().all()
        for jid in ids:
            rec = self.get_job(jid)
            if rec is not None:
                yield rec

    def list_jobs(self, owner: str, limit: int = 50, offset: int = 0, status: Optional[str] = None,
                  after: Optional[Cursor] = None) -> tuple[list[dict], int]:
        """The owner's jobs newest first (the owner+created index), after the cursor ``after`` if given, and
        their total."""
        c = t.jobs.c
        where = [c.owner == owner] + ([c.status == str(status)] if status is not None else []) + \
            ([after.before(c.created_at, c.id)] if after is not None else [])
        with self.db.reading() as conn:
            total = _counted(conn, owner, [str(status)] if status is not None else None)
            rows = conn.execute(select(t.jobs).where(*where).order_by(c.created_at.desc(), c.id.desc())
                                .limit(limit).offset(offset)).all()
            recs = [_record(r, conn.execute(select(t.chunks).where(t.chunks.c.job_id == r.id)).all()
                            if r.chunks_of is not None else ()) for r in rows]
            for r, rec in zip(rows, recs):
                rec["notifications"] = _notifications(conn, r.id) if r.notify_state is not None else []
        return recs, total

    def active_jobs(self, owner: str) -> int:
        with self.db.reading() as conn:
            return _counted(conn, owner, list(ACTIVE))

    def attempts_of(self, jid: str) -> list[dict]:
        """The job's attempts, first first: attempt, started_at, ended_at, outcome, runner."""
        with self.db.reading() as conn:
            return [dict(r._mapping) for r in conn.execute(
                select(t.attempts).where(t.attempts.c.job_id == jid).order_by(t.attempts.c.attempt))]

    # -- idempotency -----------------------------------------------------------------------------
    def import_idempotency(self, owner: str, key_sha256: str, job_id: str, spec_sha256: str) -> bool:
        """Record a binding known by its hash (a migration); False if that key or job is bound already."""
        try:
            with self.db.writing() as conn:
                conn.execute(insert(t.idempotency).values(owner=owner, key_sha256=key_sha256, job_id=job_id,
                                                          spec_sha256=spec_sha256, created_at=now()))
        except IntegrityError:
            return False
        return True

    def idempotent_job(self, owner: str, key: str) -> Optional[dict]:
        """The binding of (owner, Idempotency-Key): {"job_id", "spec_sha256"}, or None."""
        with self.db.reading() as conn:
            row = conn.execute(select(t.idempotency.c.job_id, t.idempotency.c.spec_sha256).where(
                t.idempotency.c.owner == owner, t.idempotency.c.key_sha256 == _key_hash(owner, key))).first()
        return {"job_id": row.job_id, "spec_sha256": row.spec_sha256} if row else None


def _count(conn: Connection, deltas: dict[tuple[str, str], int]) -> None:
    """Add ``deltas`` to the (owner, status) counts, rows in sorted order (two transactions that move jobs
    between the same statuses take the rows' locks in one order: no deadlock)."""
    if conn.dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as upsert
    else:
        from sqlalchemy.dialects.sqlite import insert as upsert
    for (owner, status), delta in sorted(deltas.items()):
        if delta:
            stmt = upsert(t.job_counts).values(owner=owner, status=str(status), n=delta)
            conn.execute(stmt.on_conflict_do_update(index_elements=["owner", "status"],
                                                    set_={"n": t.job_counts.c.n + delta}))


def _counted(conn: Connection, owner: str, statuses: Optional[list[str]]) -> int:
    q = select(func.coalesce(func.sum(t.job_counts.c.n), 0)).where(t.job_counts.c.owner == owner)
    if statuses is not None:
        q = q.where(t.job_counts.c.status.in_(statuses))
    return int(conn.execute(q).scalar())


def _key_hash(owner: str, key: str) -> str:
    """sha256 of owner NUL key: the name the file store gave the binding, so a migrated key finds its job."""
    return hashlib.sha256(f"{owner}\0{key}".encode("utf-8")).hexdigest()
