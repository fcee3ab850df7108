"""The matrices' records and folders: a mixin of :class:`jobs.store.Store` (which gives it ``db``, the
``matrices`` and ``uploads`` folders). A matrix is a folder ``matrices/<id>/`` holding its file, moved into
place whole (renamed from a temporary folder) before its row is inserted, and renamed away before it is
deleted, so that a reader never sees half of one."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Iterator, Optional

from sqlalchemy import delete, func, insert, select
from sqlalchemy.exc import IntegrityError

from jobs import tables as t
from jobs.clock import now
from jobs.db import Database
from jobs.files import new_id, valid_id
from jobs.paging import Cursor


class MatrixRecords:
    """Uploaded and job-stored matrices: records in ``matrices``, bytes in folders."""

    db: Database
    matrices: Path
    uploads: Path

    def new_upload_path(self) -> Path:
        return self.uploads / f"{uuid.uuid4().hex}.part"

    def remove_partial_uploads(self, older_than: float) -> int:
        """Delete the partial uploads (``*.part`` and what the inspector wrote beside them) untouched for
        ``older_than`` seconds: left by an API process that died mid-upload. Return how many."""
        cutoff, n = time.time() - older_than, 0
        for p in self.uploads.glob("*.part*"):
            with contextlib.suppress(FileNotFoundError):
                if p.is_file() and p.stat().st_mtime < cutoff:
                    p.unlink()
                    n += 1
        return n

    def add_matrix(self, owner: str, meta: dict, source: Path, *, move: bool) -> dict:
        """Store ``source`` (moved or copied) as a new matrix; return its metadata (with ``id``)."""
        mid = new_id("mat")
        folder = self.matrices / mid
        tmp_folder = self.matrices / f".{mid}.tmp"
        tmp_folder.mkdir(parents=True)
        fname = f"{meta['name']}.{meta['stored_format']}"
        target = tmp_folder / fname
        if move:
            os.replace(source, target)
        else:
            shutil.copyfile(source, target)
        meta = {**meta, "id": mid, "owner": owner, "file": fname, "bytes": target.stat().st_size,
                "created_at": now()}
        os.replace(tmp_folder, folder)
        try:
            self.insert_matrix(meta)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)        # no file without its record
            raise
        return meta

    def insert_matrix(self, meta: dict) -> bool:
        """Record a matrix whose file is in place; False if its id is recorded already."""
        try:
            with self.db.writing() as conn:
                conn.execute(insert(t.matrices).values(
                    id=meta["id"], owner=meta["owner"], created_at=meta["created_at"], bytes=int(meta["bytes"]),
                    source_job=meta.get("source_job"), meta=json.dumps(meta, allow_nan=False)))
        except IntegrityError:
            return False
        return True

    def get_matrix(self, mid: str) -> Optional[dict]:
        if not valid_id(mid, "mat"):
            return None
        with self.db.reading() as conn:
            text = conn.execute(select(t.matrices.c.meta).where(t.matrices.c.id == mid)).scalar()
        return json.loads(text) if text is not None else None

    def matrix_path(self, meta: dict) -> Path:
        return self.matrices / meta["id"] / meta["file"]

    def delete_matrix(self, mid: str) -> bool:
        if not valid_id(mid, "mat"):
            return False
        with self.db.writing() as conn:
            gone = conn.execute(delete(t.matrices).where(t.matrices.c.id == mid)).rowcount
        self.remove_matrix_files(mid)
        return bool(gone)

    def remove_matrix_files(self, mid: str) -> None:
        """Delete a matrix's folder (its record deleted already): renamed first, so that a reader never sees
        it half gone."""
        folder = self.matrices / mid
        if folder.is_dir():
            trash = self.matrices / f".{mid}.{uuid.uuid4().hex[:8]}.deleted"
            with contextlib.suppress(FileNotFoundError):      # another process removed it first
                os.replace(folder, trash)
                shutil.rmtree(trash, ignore_errors=True)

    def iter_matrices(self, owner: Optional[str] = None) -> Iterator[dict]:
        q = select(t.matrices.c.meta).order_by(t.matrices.c.created_at.desc(), t.matrices.c.id.desc())
        if owner is not None:
            q = q.where(t.matrices.c.owner == owner)
        with self.db.reading() as conn:
            rows = conn.execute(q).scalars().all()
        for text in rows:
            yield json.loads(text)

    def list_matrices(self, owner: str, limit: int = 50,
                      after: Optional[Cursor] = None) -> tuple[list[dict], int]:
        """The owner's matrices newest first, after the cursor ``after`` if given, and their total."""
        c = t.matrices.c
        where = [c.owner == owner] + ([after.before(c.created_at, c.id)] if after is not None else [])
        with self.db.reading() as conn:
            total = int(conn.execute(select(func.count()).select_from(t.matrices).where(c.owner == owner)).scalar())
            rows = conn.execute(select(c.meta).where(*where).order_by(c.created_at.desc(), c.id.desc())
                                .limit(limit)).scalars().all()
        return [json.loads(m) for m in rows], total

    def drop_job_matrices(self, owner: str, job_id: str) -> int:
        """Delete the matrices a job stored (``source_job``); return how many."""
        with self.db.reading() as conn:
            mine = conn.execute(select(t.matrices.c.id).where(t.matrices.c.owner == owner,
                                                              t.matrices.c.source_job == job_id)).scalars().all()
        for mid in mine:
            self.delete_matrix(mid)
        return len(mine)

    def stored_bytes(self, owner: str) -> int:
        with self.db.reading() as conn:
            return int(conn.execute(select(func.coalesce(func.sum(t.matrices.c.bytes), 0))
                                    .where(t.matrices.c.owner == owner)).scalar())

