"""A job's heartbeat as one conditional UPDATE, through the plain DB-API driver (sqlite3, psycopg) rather than
SQLAlchemy: the heartbeat child (:mod:`jobs.heartbeat`) starts with every job and chunk, and SQLAlchemy's
import alone takes a second on a loaded machine, longer than a short stale limit. The store runs the same
statement (:meth:`jobs.store.Store.beat`)."""
from __future__ import annotations

from typing import Any, Optional

from jobs.clock import now

BEAT_SQL = "UPDATE jobs SET heartbeat_at = {now}, version = version + 1 WHERE id = {id} AND status = 'running'"
STATUS_SQL = "SELECT status FROM jobs WHERE id = {id}"


class Beater:
    """Beats one database (the store's URL); reconnects after a failed beat (a database restarted)."""

    def __init__(self, url: str):
        self.url = url
        self.conn: Any = None
        self.style: dict[str, str] = {}

    def _connect(self) -> None:
        if self.url.startswith("sqlite:///"):
            import sqlite3
            self.conn = sqlite3.connect(self.url[len("sqlite:///"):], timeout=60, isolation_level=None)
            self.style = {"now": ":now", "id": ":id"}
        else:
            import psycopg
            scheme, _, rest = self.url.partition("://")
            self.conn = psycopg.connect(f"postgresql://{rest}", autocommit=True)
            self.style = {"now": "%(now)s", "id": "%(id)s"}

    def beat(self, job_id: str) -> Optional[str]:
        """Renew the job's heartbeat if it is running; return its status (None: no such job)."""
        if self.conn is None:
            self._connect()
        try:
            if self.conn.execute(BEAT_SQL.format(**self.style), {"now": now(), "id": job_id}).rowcount:
                return "running"
            row = self.conn.execute(STATUS_SQL.format(id=self.style["id"]), {"id": job_id}).fetchone()
        except Exception:
            self.close()
            raise
        return row[0] if row else None

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None
