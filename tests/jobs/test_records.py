"""The SQL records (both backends): one consistent record under racing writers from several processes,
the outbox, a keyed retry after a broker failure, a chunk whose worker died, attempts, partial uploads."""
from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time

from jobs import outbox
from jobs.store import Store, ago, new_id, now, runner_dead
from jobs.execute import execute, this_host


def _bump(data_dir: str, url, jid: str, n: int) -> None:
    st = Store(data_dir, url)
    for _ in range(n):
        st.update_job(jid, lambda r: r.update(attempts=r["attempts"] + 1))


def test_racing_writers_in_several_processes_lose_no_update(store_factory, database_url):
    st = store_factory()
    jid = st.create_job("alice", {"name": "x"})["id"]
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_bump, args=(str(st.root), database_url, jid, 20)) for _ in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    assert st.get_job(jid)["attempts"] == 80


def test_a_recorded_job_owes_its_message_until_it_is_sent_and_again_if_it_never_starts(store_factory):
    st = store_factory()
    jid = st.create_job("alice", {"name": "x"})["id"]
    assert st.get_job(jid)["outbox"] == "pending"
    assert st.outbox_due(pending_after=60, resend_after=600) == []          # its sender is still at it
    assert st.outbox_due(pending_after=0, resend_after=600) == [jid]        # its sender died
    sent = []
    assert outbox.resend_due(st, sent.append, resend_after=600, pending_after=0) == {jid: "sent"}
    assert sent == [jid] and st.get_job(jid)["outbox"] == "sent"
    assert st.outbox_due(pending_after=0, resend_after=600) == []
    assert st.outbox_due(pending_after=0, resend_after=0) == [jid]          # sent, lost by the broker
    st.update_job(jid, lambda r: r.update(status="running", outbox=None))   # a worker started it
    assert st.outbox_due(pending_after=0, resend_after=0) == []

    def down(_):
        raise ConnectionError("broker down")
    other = st.create_job("alice", {"name": "y"})["id"]
    assert outbox.resend_due(st, down, resend_after=600, pending_after=0) == {}
    assert st.get_job(other)["outbox"] == "pending"                           # still owed


def test_a_keyed_retry_after_a_broker_failure_queues_the_job_again(store_factory):
    st = store_factory()
    rec, created = st.create_job_once("alice", {"name": "x"}, new_id("job"), idempotency=("k", "h"))
    assert created
    outbox.fail_unsent(st, rec["id"], "OperationalError")
    assert st.get_job(rec["id"])["error"]["code"] == "broker_unavailable"
    again, must_send = outbox.revive_for_retry(st, st.idempotent_job("alice", "k")["job_id"])
    assert must_send and again["status"] == "queued" and again["error"] is None and again["outbox"] == "pending"
    st.mark_sent(rec["id"])
    assert outbox.revive_for_retry(st, rec["id"]) == (st.get_job(rec["id"]), False)   # sent: nothing to do


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_chunk_whose_worker_died_runs_again_at_once_and_a_live_ones_does_not(store_factory):
    st = store_factory()
    jid = st.create_job("alice", {"name": "x"})["id"]
    st.update_job(jid, lambda r: r.update(status="running", attempts=1, chunks={"of": 2, "done": [], "started": [],
                                                                                "dispatched_at": now()}))
    host = this_host()
    dead = f"{host}/{_dead_pid()}"
    assert runner_dead(dead, host) and not runner_dead(f"{host}/{os.getpid()}", host)
    assert not runner_dead(f"elsewhere/{_dead_pid()}", host)                 # another host: its heartbeat decides
    first = st.claim_chunk(jid, 0, dead, host)
    assert first.run and not first.retaken and first.record["chunks"]["started"] == [0]
    again = st.claim_chunk(jid, 0, f"{host}/{os.getpid()}", host)           # redelivered: its worker died
    assert again.run and again.retaken
    assert not st.claim_chunk(jid, 0, f"{host}/1", host).run                # a live runner holds it now
    st.update_job(jid, lambda r: r["chunks"].update(done=[0]))
    assert not st.claim_chunk(jid, 0, dead, host).run                       # done: never twice


def test_attempts_are_recorded_one_row_per_start(store_factory):
    st = store_factory()
    jid = st.create_job("alice", {"name": "x"})["id"]
    for _ in range(3):                  # three starts, each losing its worker (the record is requeued)
        st.update_job(jid, lambda r: r.update(status="queued", runner=None))
        assert execute(st, jid, max_attempts=3, heartbeat_seconds=1) == "failed"    # not a valid spec
    rec = st.get_job(jid)
    assert rec["status"] == "failed" and rec["attempts"] == 3
    rows = st.attempts_of(jid)
    assert [r["attempt"] for r in rows] == [1, 2, 3] and all(r["outcome"] == "failed" for r in rows)


def test_a_running_job_delivered_again_runs_only_if_its_worker_died(store_factory):
    st = store_factory()
    jid = st.create_job("alice", {"name": "x"})["id"]
    st.update_job(jid, lambda r: r.update(status="running", attempts=1, runner=f"{this_host()}/{os.getppid()}",
                                          started_at=now(), heartbeat_at=now()))
    assert execute(st, jid, max_attempts=3, heartbeat_seconds=1) == "running"     # a second message: skipped
    assert st.get_job(jid)["attempts"] == 1
    st.update_job(jid, lambda r: r.update(runner=f"{this_host()}/{_dead_pid()}"))
    assert execute(st, jid, max_attempts=3, heartbeat_seconds=1) == "failed"      # taken over, then ran
    assert st.get_job(jid)["attempts"] == 2


def test_partial_uploads_left_by_a_dead_api_are_removed(store_factory):
    st = store_factory()
    old, fresh = st.new_upload_path(), st.new_upload_path()
    for p in (old, fresh, old.with_name(old.name + ".M.npy")):
        p.write_bytes(b"x")
    past = time.time() - 7200
    os.utime(old, (past, past))
    os.utime(old.with_name(old.name + ".M.npy"), (past, past))
    assert st.remove_partial_uploads(3600) == 2
    assert [p.name for p in st.uploads.iterdir()] == [fresh.name]


def test_listing_reads_newest_first_with_total_and_status(store_factory):
    st = store_factory()
    ids = [st.create_job("alice", {"name": f"j{i}"})["id"] for i in range(5)]
    st.create_job("bob", {"name": "other"})
    st.update_job(ids[1], lambda r: r.update(status="running"))
    recs, total = st.list_jobs("alice", limit=2)
    assert total == 5 and [r["id"] for r in recs] == ids[::-1][:2]
    recs, total = st.list_jobs("alice", status="running")
    assert total == 1 and recs[0]["id"] == ids[1]
    assert st.active_jobs("alice") == 5 and st.active_jobs("bob") == 1
    assert ago(10) < now()


def test_what_a_terminated_cancelled_job_left_is_dropped(store_factory, tmp_path):
    """A cancelled job whose worker process was terminated never ran its own clean-up: its partial results,
    mode shapes, work folder and the matrices a liquid or reduce job stored go (and nothing of another job)."""
    from jobs.lifecycle import drop_unfinished_files
    st = store_factory()
    spec = {"type": "liquid", "name": "t"}
    rec = st.create_job("alice", spec)
    other = st.create_job("alice", spec)
    for jid in (rec["id"], other["id"]):
        st.put_partial(jid, 0, {"partial": 1}, "cases")
        st.put_shapes(jid, 0, b"x")
        (st.uploads / f"{jid}.out").mkdir()
        src = tmp_path / f"{jid}.npy"
        src.write_bytes(b"\x93NUMPY")
        st.add_matrix("alice", {"name": "m", "stored_format": "npy", "source_job": jid}, src, move=True)
    drop_unfinished_files(st, st.get_job(rec["id"]))
    assert st.get_partial(rec["id"], 0, "cases") is None and st.shapes_path(rec["id"], 0) is None
    assert not (st.uploads / f"{rec['id']}.out").exists()
    assert st.drop_job_matrices("alice", rec["id"]) == 0
    assert st.get_partial(other["id"], 0, "cases") == {"partial": 1} and st.shapes_path(other["id"], 0)
    assert (st.uploads / f"{other['id']}.out").is_dir() and st.drop_job_matrices("alice", other["id"]) == 1
