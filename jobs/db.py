"""Database engines for the store: SQLite in the data directory by default (WAL), PostgreSQL (psycopg 3)
when ``FREEFREE_DATABASE_URL`` names one. The schema is brought to the newest Alembic revision when a
process first opens a database (under a lock, so that an API and its workers starting together migrate
once).

SQLite: write transactions begin IMMEDIATE (the database's write lock is taken at BEGIN, so a
read-modify-write never loses an update to another process), reads are deferred and, in WAL mode, never
wait for a writer. PostgreSQL: a write reads the row FOR UPDATE.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import Connection, make_url

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
SQLITE_FILE = "freefree.sqlite"
_ADVISORY_LOCK = 0x66726565          # "free": one migrating process at a time on a PostgreSQL database


def default_url(data_dir: Path) -> str:
    return f"sqlite:///{Path(data_dir).resolve() / SQLITE_FILE}"


def normalise_url(url: str) -> str:
    """``postgresql://`` and ``postgres://`` select psycopg 3 (SQLAlchemy's default there is psycopg2)."""
    for prefix in ("postgresql://", "postgres://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix):]
    return url


@dataclass(frozen=True)
class Database:
    """A read engine and a write engine on one database (the same engine on PostgreSQL)."""
    url: str
    read: Engine
    write: Engine

    @property
    def sqlite(self) -> bool:
        return self.read.dialect.name == "sqlite"

    @contextlib.contextmanager
    def reading(self) -> Iterator[Connection]:
        with self.read.connect() as conn:
            yield conn

    @contextlib.contextmanager
    def writing(self) -> Iterator[Connection]:
        """One write transaction: committed when the block ends, rolled back on an exception."""
        with self.write.begin() as conn:
            yield conn


def _sqlite_engine(url: str, begin: str) -> Engine:
    engine = create_engine(url, connect_args={"timeout": 60, "check_same_thread": False})

    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record):
        dbapi_conn.isolation_level = None             # the driver's own BEGIN off: ours below
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")         # a committed record survives a power cut
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=60000")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql(begin)
    return engine


def _open(url: str) -> Database:
    if make_url(url).get_backend_name() == "sqlite":
        return Database(url, _sqlite_engine(url, "BEGIN"), _sqlite_engine(url, "BEGIN IMMEDIATE"))
    engine = create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=10)
    return Database(url, engine, engine)


@contextlib.contextmanager
def _migration_lock(db: Database, conn: Connection) -> Iterator[None]:
    if not db.sqlite:
        conn.exec_driver_sql(f"SELECT pg_advisory_lock({_ADVISORY_LOCK})")
        try:
            yield
        finally:
            conn.exec_driver_sql(f"SELECT pg_advisory_unlock({_ADVISORY_LOCK})")
        return
    path = make_url(db.url).database
    with open(f"{path}.migrate-lock", "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def migrate(db: Database) -> None:
    """Bring the schema to the newest revision (a no-op when it is there)."""
    from alembic import command
    from alembic.config import Config
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with db.write.connect() as conn:
        if db.sqlite:
            conn.exec_driver_sql("PRAGMA foreign_keys=OFF")   # batch migrations copy tables
        with _migration_lock(db, conn):
            cfg.attributes["connection"] = conn
            command.upgrade(cfg, "head")
            conn.commit()
        if db.sqlite:
            conn.exec_driver_sql("PRAGMA foreign_keys=ON")


_open_dbs: dict[str, Database] = {}
_guard = threading.Lock()


def database(url: str, *, migrated: bool = True) -> Database:
    """The process's :class:`Database` for ``url`` (one pool per process), migrated on first use."""
    url = normalise_url(url)
    with _guard:
        db = _open_dbs.get(url)
        if db is None:
            if make_url(url).get_backend_name() == "sqlite":
                Path(make_url(url).database).parent.mkdir(parents=True, exist_ok=True)
            db = _open(url)
            if migrated:
                migrate(db)
            _open_dbs[url] = db
        return db


def _after_fork() -> None:
    """A forked child (a Celery pool process) must not use its parent's connections."""
    for db in _open_dbs.values():
        db.read.dispose(close=False)
        if db.write is not db.read:
            db.write.dispose(close=False)


os.register_at_fork(after_in_child=_after_fork)


def close_all() -> None:
    with _guard:
        for db in _open_dbs.values():
            db.read.dispose()
            db.write.dispose()
        _open_dbs.clear()
