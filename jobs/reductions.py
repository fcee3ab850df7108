"""Kept reductions: the Craig-Bampton models of the parts an owner's jobs reduced, by reduction key
(:func:`jobs.translate.reduction_key`), so that a later job of the same owner with the same part uses the
kept model instead of reducing it again.

Layout: ``reduced/<sha256 of the owner>/<key>.<random>.npz`` under the data directory (the format of
:mod:`freefree.reduced_io`), one row per (owner, key) in ``reductions`` naming the file and its sha256, and
one row per (job, key) in ``job_reductions`` for each live job that made or used it (retention keeps those).

A model is written to a temporary file, fsynced, renamed into place (and the folder fsynced), and only then
recorded: a crash before the record leaves a file nobody finds (the table is the index), never a record of a
half-written file. A file is read back only when its bytes hash to the recorded sha256; one that does not (or
that is gone) counts as not kept, and the part is reduced again. Owners never share: every lookup names the
owner. Two jobs that reduce the same part at once both write; the first record wins and the second file is
removed.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Optional

from sqlalchemy import Delete, delete, exists, insert, select, tuple_, update
from sqlalchemy.engine import Connection
from sqlalchemy.exc import IntegrityError

from jobs import tables as t
from jobs.clock import now
from jobs.store import Store

if TYPE_CHECKING:          # the numerics load with the first reduction read or written, not with the API
    from freefree.substructures import ReducedPart

log = logging.getLogger("freefree.reductions")
FOLDER = "reduced"


def _owner_folder(owner: str) -> str:
    return hashlib.sha256(owner.encode("utf-8")).hexdigest()[:32]


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass(frozen=True)
class Taken:
    """A kept reduction read back, and the job that made it."""
    part: "ReducedPart"
    source_job: Optional[str]


@dataclass(frozen=True)
class Kept:
    """A kept reduction as recorded: its file (relative to the reductions folder) and the file's sha256."""
    file: str
    sha256: str


class Reductions:
    """The kept reductions of a :class:`jobs.store.Store`."""

    def __init__(self, store: Store):
        self.store = store
        self.root = store.root / FOLDER

    # -- reading ---------------------------------------------------------------------------------
    def kept(self, owner: str, key: str) -> Optional[Kept]:
        """The record of the owner's reduction ``key``, or None."""
        c = t.reductions.c
        with self.store.db.reading() as conn:
            row = conn.execute(select(c.file, c.sha256).where(c.owner == owner, c.key == key)).first()
        return Kept(row.file, row.sha256) if row else None

    def take(self, owner: str, key: str, job_id: str) -> Optional[Taken]:
        """The owner's reduction ``key`` for job ``job_id`` (recorded as a use in the same transaction that
        finds it, so retention keeps it from then on), or None when none is kept, its file is gone or its
        bytes do not match the record."""
        c = t.reductions.c
        with self.store.db.writing() as conn:
            row = conn.execute(select(c.file, c.sha256, c.source_job).where(c.owner == owner, c.key == key)).first()
            if row is None:
                return None
            conn.execute(update(t.reductions).where(c.owner == owner, c.key == key).values(used_at=now()))
            _reference(conn, job_id, owner, key)
        try:
            data = (self.root / row.file).read_bytes()
        except (FileNotFoundError, NotADirectoryError):
            log.warning("reduction %s of %s: its file %s is gone; reducing again", key[:12], owner, row.file)
            return None
        if hashlib.sha256(data).hexdigest() != row.sha256:
            log.warning("reduction %s of %s: its file does not match its sha256; reducing again", key[:12], owner)
            return None
        from freefree.reduced_io import read_reduced
        return Taken(read_reduced(io.BytesIO(data)), row.source_job)

    # -- writing ---------------------------------------------------------------------------------
    def put(self, owner: str, key: str, part: ReducedPart, job_id: str) -> None:
        """Keep ``part`` as the owner's reduction ``key`` made by ``job_id``: the file durably in place first
        (temporary file, fsync, rename, folder fsync), then its record and the job's use."""
        from freefree.reduced_io import write_reduced
        buf = io.BytesIO()
        write_reduced(part, buf)
        data = buf.getvalue()
        folder = self.root / _owner_folder(owner)
        folder.mkdir(parents=True, exist_ok=True)
        name = f"{key}.{uuid.uuid4().hex[:12]}.npz"
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, folder / name)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        _fsync_dir(folder)
        rel, t0 = f"{folder.name}/{name}", now()
        try:
            with self.store.db.writing() as conn:
                conn.execute(insert(t.reductions).values(owner=owner, key=key, file=rel, bytes=len(data),
                                                         sha256=hashlib.sha256(data).hexdigest(), created_at=t0,
                                                         used_at=t0, source_job=job_id))
                _reference(conn, job_id, owner, key)
        except IntegrityError:                   # another job kept the same reduction first: use its record
            (folder / name).unlink(missing_ok=True)
            with self.store.db.writing() as conn:
                _reference(conn, job_id, owner, key)

    def forget(self, owner: str, key: str) -> None:
        """Drop a record whose file cannot be used (gone, or not matching), so that the next reduction of
        the part is kept in its place."""
        c = t.reductions.c
        with self.store.db.writing() as conn:
            file = conn.execute(delete(t.reductions).where(c.owner == owner, c.key == key)
                                .returning(c.file)).scalar()
        if file:
            (self.root / file).unlink(missing_ok=True)

    def remove_files(self, files: list[str]) -> None:
        for f in files:
            (self.root / f).unlink(missing_ok=True)

    def used_by(self, job_id: str) -> list[str]:
        """The keys of the reductions a job made or used (while it is live)."""
        with self.store.db.reading() as conn:
            return sorted(conn.execute(select(t.job_reductions.c.key)
                                       .where(t.job_reductions.c.job_id == job_id)).scalars())


def _reference(conn: Connection, job_id: str, owner: str, key: str) -> None:
    """Record that ``job_id`` uses the owner's reduction ``key`` (once)."""
    jr = t.job_reductions.c
    if conn.execute(select(jr.key).where(jr.job_id == job_id, jr.key == key)).first() is None:
        conn.execute(insert(t.job_reductions).values(job_id=job_id, key=key, owner=owner))


def deleting_unused(cutoff: str, batch: int) -> Delete:
    """Retention: delete the reductions last used before ``cutoff`` that no live job uses (oldest first, at
    most ``batch``; rows another sweeper holds are skipped), returning their files."""
    r = t.reductions.alias("due")
    used = exists().where(t.job_reductions.c.owner == r.c.owner, t.job_reductions.c.key == r.c.key)
    due = (select(r.c.owner, r.c.key).where(r.c.used_at < cutoff, ~used).order_by(r.c.used_at).limit(batch)
           .with_for_update(skip_locked=True))
    c = t.reductions.c
    return delete(t.reductions).where(tuple_(c.owner, c.key).in_(due)).returning(c.file)


@dataclass(frozen=True)
class Got:
    """A part's reduction as a job got it: ``reused`` (an earlier job made it) and ``made`` (reduced now)."""
    part: "ReducedPart"
    reused: bool
    made: bool


@dataclass
class KeptReductions:
    """The :data:`jobs.translate.ReduceFn` of one job in the store: a part whose key the owner has kept is
    taken from there (``reused`` unless this job made it: a redelivered task finds its own), any other is
    reduced now and kept. ``reused``: by key, what the tasks that reduced a job's parts side by side found
    (the task that assembles takes them all, and says what they found)."""
    reductions: Reductions
    owner: str
    job_id: str
    reused: Mapping[str, bool] = field(default_factory=dict)

    def __call__(self, key: str, reduce: Callable[[], "ReducedPart"]) -> tuple["ReducedPart", bool]:
        got = self.take_or_reduce(key, reduce)
        return got.part, got.reused

    def take_or_reduce(self, key: str, reduce: Callable[[], "ReducedPart"]) -> Got:
        """The reduction ``key``: taken if kept, else ``reduce()`` and kept."""
        taken = self.reductions.take(self.owner, key, self.job_id)
        if taken is not None:
            return Got(taken.part, self.reused.get(key, taken.source_job != self.job_id), made=False)
        if self.reductions.kept(self.owner, key) is not None:
            self.reductions.forget(self.owner, key)
        part = reduce()
        self.reductions.put(self.owner, key, part, self.job_id)
        return Got(part, self.reused.get(key, False), made=True)
