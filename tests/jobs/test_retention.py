"""Retention (jobs/retention.py) on both backends, aged with a manual clock: which results, records and
matrices go and which stay; bounded sweeps; the steps read by index; the migration's references."""
from __future__ import annotations

import re

import numpy as np
from sqlalchemy import func, select

from jobs import outbox, retention
from jobs import tables as t
from jobs.clock import ManualClock, now, shift
from jobs.store import Store, new_id

DAYS = 30.0


def _finish(st: Store, jid: str, status: str = "succeeded", at: str | None = None, chunks: int = 0) -> None:
    """Run the job through one attempt to ``status`` at ``at`` (now), with its result (and partial) files."""
    st.update_job(jid, lambda r: r.update(status="running", attempts=1, started_at=now(), runner="h/1",
                                          **({"chunks": {"of": chunks, "done": [], "started": list(range(chunks)),
                                                         "dispatched_at": now()}} if chunks else {})))
    for i in range(chunks):
        st.put_partial(jid, i, {"part": i})
    if status == "succeeded":
        st.put_result(jid, {"cases": [{"name": jid}]})
    st.update_job(jid, lambda r: r.update(status=status, finished_at=at or now(),
                                          **({"chunks": dict(r["chunks"], done=list(range(chunks)))} if chunks else {})))


def _matrix(st: Store, owner: str = "alice", created_at: str | None = None, source_job: str | None = None,
            n: int = 3) -> dict:
    """A stored n x n matrix (its file and record), created at ``created_at`` (now)."""
    mid = new_id("mat")
    (st.matrices / mid).mkdir()
    np.save(st.matrices / mid / "M.npy", np.eye(n))
    meta = {"id": mid, "owner": owner, "name": "M", "file": "M.npy", "stored_format": "npy", "kind": "matrix",
            "shape": [n, n], "bytes": (st.matrices / mid / "M.npy").stat().st_size,
            "created_at": created_at or now(), "source_job": source_job}
    assert st.insert_matrix(meta)
    return meta


def _spec(*mids: str) -> dict:
    return {"name": "uses", "model": {"mass": {"id": mids[0]}, "stiffness": {"id": mids[-1]}},
            "frf": {"outputs": [{"name": "o", "otm": {"id": m}} for m in mids[1:-1]]}}


def _rows(st: Store, table, **where) -> int:
    with st.db.reading() as conn:
        return int(conn.execute(select(func.count()).select_from(table)
                                .where(*[table.c[k] == v for k, v in where.items()])).scalar())


def test_finished_jobs_lose_their_results_then_their_records_and_unfinished_ones_never(store_factory):
    st = store_factory()
    clock = ManualClock()
    done, _ = st.create_job_once("alice", {"name": "done"}, new_id("job"), idempotency=("key-1", "h1"))
    done = done["id"]
    _finish(st, done, chunks=2)
    failed = st.create_job("alice", {"name": "failed"})["id"]
    outbox.fail_unsent(st, failed, "OperationalError")    # the broker was away: a keyed retry queues it again
    cancelled = st.create_job("bob", {"name": "cancelled"})["id"]
    _finish(st, cancelled, "cancelled")
    queued = st.create_job("alice", {"name": "queued"})["id"]
    running = st.create_job("alice", {"name": "running"})["id"]
    st.update_job(running, lambda r: r.update(status="running", attempts=1, started_at=now(), heartbeat_at=now()))
    clock.advance(days=10)
    recent = st.create_job("alice", {"name": "recent"})["id"]
    _finish(st, recent, at=clock())                     # finished ten days after the others
    assert retention.sweep(st, DAYS, clock=clock).expired == []     # 10 days on: nothing is due
    assert _rows(st, t.chunks, job_id=done) == 2 and _rows(st, t.attempts, job_id=done) == 1

    clock.advance(days=20, seconds=60)                  # 30 days and a minute after the first ones finished
    swept = retention.sweep(st, DAYS, clock=clock)
    assert sorted(swept.expired) == sorted([done, failed, cancelled]) and swept.deleted == []
    first_expiry = clock()
    for jid, status in ((done, "succeeded"), (failed, "failed"), (cancelled, "cancelled")):
        rec = st.get_job(jid)
        assert rec["expired_at"] == first_expiry and rec["status"] == status
    assert st.get_job(failed)["error"] == {"code": "broker_unavailable",              # the record is kept
                                           "message": "the job could not be queued (OperationalError)"}
    assert st.result_path(done) is None and st.get_partial(done, 0) is None and st.get_partial(done, 1) is None
    assert st.get_result(recent) == {"cases": [{"name": recent}]} and st.get_job(recent)["expired_at"] is None
    assert st.get_job(queued)["expired_at"] is None and st.get_job(running)["expired_at"] is None
    assert st.list_jobs("alice")[1] == 5 and st.list_jobs("bob")[1] == 1                 # still listed
    assert st.idempotent_job("alice", "key-1") == {"job_id": done, "spec_sha256": "h1"}
    again, must_send = outbox.revive_for_retry(st, failed)          # but not once it expired
    assert again["status"] == "failed" and not must_send
    assert not retention.sweep(st, DAYS, clock=clock)               # done once

    clock.advance(days=DAYS, seconds=60)                # the records' own period after they expired
    swept = retention.sweep(st, DAYS, clock=clock)
    assert sorted(swept.deleted) == sorted([done, failed, cancelled])
    assert swept.expired == [recent]                    # 30 days after it finished, meanwhile
    for jid in (done, failed, cancelled):
        assert st.get_job(jid) is None and st.attempts_of(jid) == []
        assert _rows(st, t.chunks, job_id=jid) == 0 and _rows(st, t.idempotency, job_id=jid) == 0
    assert st.idempotent_job("alice", "key-1") is None
    recs, total = st.list_jobs("alice")
    assert total == 3 and sorted(r["id"] for r in recs) == sorted([queued, running, recent])
    assert st.list_jobs("alice", status="succeeded")[1] == 1 and st.list_jobs("alice", status="failed")[1] == 0
    assert st.list_jobs("bob") == ([], 0) and st.active_jobs("alice") == 2

    clock.advance(days=3650)                            # ten years: a job that never finished never expires
    swept = retention.sweep(st, DAYS, clock=clock)
    assert swept.deleted == [recent] and swept.expired == []
    assert [r["id"] for r in st.list_jobs("alice")[0]] == [running, queued]
    assert st.get_job(queued)["status"] == "queued" and st.get_job(running)["expired_at"] is None


def test_old_matrices_go_unless_a_live_job_uses_them_and_the_quota_follows(store_factory):
    st = store_factory()
    clock = ManualClock()
    unused = _matrix(st)
    for_queued, for_finished, for_expiring = _matrix(st), _matrix(st), _matrix(st, n=5)
    shared = _matrix(st)                                  # used by a queued job and by a job that expires
    bobs = _matrix(st, owner="bob", n=4)
    queued = st.create_job("alice", _spec(for_queued["id"], shared["id"]))["id"]
    expiring = st.create_job("alice", _spec(for_expiring["id"], shared["id"]))["id"]
    _finish(st, expiring)
    made_by_expiring = _matrix(st, source_job=expiring)  # a reduce job's output
    clock.advance(days=20)
    finished = st.create_job("alice", _spec(for_finished["id"]))["id"]
    _finish(st, finished, at=clock())
    made_by_finished = _matrix(st, source_job=finished, created_at=clock())
    new = _matrix(st, created_at=clock())                 # uploaded 20 days on: young
    with st.db.reading() as conn:
        refs = {(r.job_id, r.matrix_id) for r in conn.execute(select(t.job_matrices))}
    assert refs == {(queued, for_queued["id"]), (queued, shared["id"]), (expiring, for_expiring["id"]),
                    (expiring, shared["id"]), (finished, for_finished["id"])}
    everything = [unused, for_queued, for_finished, for_expiring, shared, made_by_expiring, made_by_finished, new]
    assert st.stored_bytes("alice") == sum(m["bytes"] for m in everything)
    assert retention.sweep(st, DAYS, clock=clock).matrices == []    # 20 days: none is old enough

    clock.advance(days=10, seconds=60)
    swept = retention.sweep(st, DAYS, clock=clock)
    assert swept.expired == [expiring]
    gone = [unused, for_expiring, made_by_expiring, bobs]
    assert sorted(swept.matrices) == sorted(m["id"] for m in gone)
    for m in gone:
        assert st.get_matrix(m["id"]) is None and not (st.matrices / m["id"]).exists()
    kept = [for_queued, shared, for_finished, made_by_finished, new]
    for m in kept:
        assert st.get_matrix(m["id"])["bytes"] == m["bytes"] and st.matrix_path(m).is_file()
    assert st.stored_bytes("alice") == sum(m["bytes"] for m in kept) and st.stored_bytes("bob") == 0
    listed, total = st.list_matrices("alice")
    assert sorted(m["id"] for m in listed) == sorted(m["id"] for m in kept) and total == len(kept)
    assert not list(st.matrices.glob(".*"))              # no folder left half deleted

    clock.advance(days=DAYS)                            # the finished job expires: its two matrices go
    swept = retention.sweep(st, DAYS, clock=clock)
    assert swept.expired == [finished]
    assert sorted(swept.matrices) == sorted([for_finished["id"], made_by_finished["id"], new["id"]])
    assert sorted(m["id"] for m in st.iter_matrices("alice")) == sorted([for_queued["id"], shared["id"]])
    assert st.stored_bytes("alice") == for_queued["bytes"] + shared["bytes"]
    st.update_job(queued, lambda r: r.update(status="cancelled", finished_at=clock()))
    clock.advance(days=DAYS, seconds=60)
    swept = retention.sweep(st, DAYS, clock=clock)      # cancelled 30 days ago: its matrices go with it
    assert swept.expired == [queued] and sorted(swept.matrices) == sorted([for_queued["id"], shared["id"]])
    assert st.stored_bytes("alice") == 0 and st.list_matrices("alice") == ([], 0)


def test_a_sweep_is_bounded_and_the_next_ones_go_on(store_factory):
    st = store_factory()
    clock = ManualClock()
    ids = []
    for i in range(7):
        ids.append(st.create_job("alice", {"name": f"j{i}"})["id"])
        _finish(st, ids[-1], at=shift(clock(), i))      # finished a second apart, in this order
    olds = [_matrix(st, created_at=shift(clock(), i))["id"] for i in range(4)]
    clock.advance(days=DAYS, seconds=60)
    sweeps = [retention.sweep(st, DAYS, clock=clock, batch=3) for _ in range(4)]
    assert [set(s.expired) for s in sweeps] == [set(ids[:3]), set(ids[3:6]), set(ids[6:]), set()]  # oldest first
    assert [set(s.matrices) for s in sweeps] == [set(olds[:3]), set(olds[3:]), set(), set()]
    clock.advance(days=DAYS, seconds=60)
    deleted = [retention.sweep(st, DAYS, clock=clock, batch=5).deleted for _ in range(3)]
    assert [len(d) for d in deleted] == [5, 2, 0] and set(deleted[0] + deleted[1]) == set(ids)
    assert st.list_jobs("alice") == ([], 0)


def test_retention_off_deletes_nothing(store_factory):
    st = store_factory()
    clock = ManualClock()
    jid = st.create_job("alice", {"name": "x"})["id"]
    _finish(st, jid)
    m = _matrix(st)
    clock.advance(days=3650)
    assert not retention.sweep(st, None, clock=clock)
    assert st.get_job(jid)["expired_at"] is None and st.get_result(jid) is not None
    assert st.get_matrix(m["id"])["id"] == m["id"]


def _plan(st: Store, stmt) -> str:
    """The database's plan of ``stmt`` (PostgreSQL with sequential scans and whole-table joins priced out,
    so that the answer is whether indexes can serve it, not which is cheaper on tables of a few rows)."""
    with st.db.reading() as conn:
        sql = str(stmt.compile(dialect=conn.dialect, compile_kwargs={"literal_binds": True}))
        if st.db.sqlite:
            return "\n".join(str(r[-1]) for r in conn.exec_driver_sql("EXPLAIN QUERY PLAN " + sql))
        for plan in ("seqscan", "hashjoin", "mergejoin", "material"):
            conn.exec_driver_sql(f"SET enable_{plan} = off")
        return "\n".join(r[0] for r in conn.exec_driver_sql("EXPLAIN " + sql))


_INDEX = re.compile(r"(?:Index Scan using|Index Only Scan using|Bitmap Index Scan on|USING INDEX|USING COVERING INDEX) "
                    r"(\w+)")


def _indexes(plan: str) -> set[str]:
    """The indexes a plan reads; it must read no table whole (SQLite's SCAN, PostgreSQL's Seq Scan)."""
    assert "Seq Scan" not in plan and not re.search(r"^SCAN ", plan, re.M), plan
    return set(_INDEX.findall(plan))


def test_each_step_reads_an_index_not_the_finished_jobs(store_factory):
    """The statements a sweep runs, as the database plans them: each finds its rows on the step's index and
    changes them by primary key (on SQLite the cascades of a deleted job are read by key too)."""
    st = store_factory()
    for _ in range(20):
        _finish(st, st.create_job("alice", _spec(_matrix(st)["id"]))["id"])
    cutoff = now()

    def pk(table: str) -> str:
        return f"sqlite_autoindex_{table}_1" if st.db.sqlite else f"{table}_pkey"
    assert _indexes(_plan(st, retention.expiring(cutoff, cutoff))) == {"ix_jobs_expiry", pk("jobs")}
    assert _indexes(_plan(st, retention.deleting_matrices(cutoff))) == {
        "ix_matrices_created", "ix_job_matrices_matrix", pk("jobs"), pk("matrices")}
    cascades = {pk("job_matrices"), pk("job_attempts"), pk("job_chunks"), pk("job_notifications"),
                pk("job_reductions")} \
        if st.db.sqlite else set()
    assert _indexes(_plan(st, retention.deleting_records(cutoff))) == {"ix_jobs_expiry", pk("jobs")} | cascades


def test_the_migration_records_the_references_of_the_jobs_it_finds(tmp_path, database_url):
    """A database at revision 0002 (before retention) with jobs: upgraded, each job's matrices are its
    references, and a job expires as one recorded after the upgrade."""
    from alembic import command
    from alembic.config import Config

    from jobs.db import MIGRATIONS, database, default_url, migrate
    from jobs.store import _row, new_record
    db = database(database_url or default_url(tmp_path / "data"), migrated=False)
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    a, b = new_id("mat"), new_id("mat")
    jobs = {new_id("job"): _spec(a, b), new_id("job"): _spec(b), new_id("job"): {"name": "none"}}
    with db.write.connect() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "0002")
        for jid, spec in jobs.items():
            row = {k: v for k, v in _row(new_record("alice", spec, jid)).items()
                   if k not in ("expired_at", "chunks_kind") and not k.startswith("notify_")}  # later revisions
            conn.execute(t.jobs.insert().values(id=jid, version=1, **row))
        conn.commit()
    migrate(db)                                           # to the newest revision
    st = Store(tmp_path / "data", database_url)
    with st.db.reading() as conn:
        refs = sorted((r.job_id, r.matrix_id) for r in conn.execute(select(t.job_matrices)))
        version = conn.exec_driver_sql("SELECT version_num FROM alembic_version").scalar()
    first, second, third = jobs
    assert refs == sorted([(first, a), (first, b), (second, b)]) and version == "0005"
    assert [st.get_job(j)["expired_at"] for j in jobs] == [None, None, None]
    assert st.get_job(first)["spec"] == jobs[first]
