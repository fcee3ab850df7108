"""The job heartbeat (jobs.heartbeat): beaten by a process of its own, so that a worker busy in a
GIL-holding LAPACK call keeps its job alive, while a dead worker's job still goes stale; and a job whose
frequency-response chunks wait in the queue is not taken for lost."""
from __future__ import annotations

import datetime as dt
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from jobs.store import Store, now
from jobs.execute import Heartbeat
from jobs.lifecycle import is_stale
from jobs.sweep import sweep_stale

REPO = Path(__file__).resolve().parents[1]


def _running_job(st: Store, **extra) -> str:
    rec = st.create_job("local", {"name": "x"})
    st.update_job(rec["id"], lambda r: r.update(status="running", attempts=1, started_at=now(),
                                                heartbeat_at=now(), **extra))
    return rec["id"]


def _beat(st: Store, jid: str) -> dt.datetime:
    return dt.datetime.fromisoformat(st.get_job(jid)["heartbeat_at"])


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


WORKER = """
import sys, time
from jobs.store import Store
from jobs.execute import Heartbeat
hb = Heartbeat(Store(sys.argv[1]), sys.argv[2], 0.2)
print(hb._proc.pid, flush=True)
time.sleep(600)
"""


def test_heartbeat_goes_on_while_the_worker_is_stuck_and_stops_when_it_dies(tmp_path):
    st = Store(tmp_path)
    jid = _running_job(st)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    worker = subprocess.Popen([sys.executable, "-c", WORKER, str(tmp_path), jid], stdout=subprocess.PIPE, env=env)
    try:
        beat_pid = int(worker.stdout.readline())
        time.sleep(0.5)
        os.kill(worker.pid, signal.SIGSTOP)          # the worker's interpreter cannot run (as in a long eig)
        t0 = _beat(st, jid)
        time.sleep(1.5)
        assert (_beat(st, jid) - t0).total_seconds() > 0.8     # the beat did not stop with it
        os.kill(worker.pid, signal.SIGKILL)          # the worker dies: its heartbeat ends with it
        worker.wait(5)
        t_end = time.monotonic()
        while _alive(beat_pid):
            assert time.monotonic() - t_end < 5, "the heartbeat outlived its worker"
            time.sleep(0.05)
        last = _beat(st, jid)
        time.sleep(0.8)
        assert _beat(st, jid) == last
    finally:
        if worker.poll() is None:
            worker.kill()


def test_heartbeat_beats_until_set_and_stops_for_a_finished_job(tmp_path):
    st = Store(tmp_path)
    jid = _running_job(st)
    t0 = _beat(st, jid)
    hb = Heartbeat(st, jid, 0.1)
    time.sleep(0.8)
    assert _beat(st, jid) > t0
    hb.set()
    hb._proc.wait(5)                                  # the child ends once its standard input closes
    last = _beat(st, jid)
    time.sleep(0.4)
    assert _beat(st, jid) == last and not hb.fell_back.is_set()
    # a job that is no longer running ends its heartbeat by itself
    jid2 = _running_job(st)
    hb2 = Heartbeat(st, jid2, 0.1)
    st.update_job(jid2, lambda r: r.update(status="cancelled"))
    hb2._proc.wait(5)
    hb2.set()


def _aged(st: Store, jid: str, seconds: float) -> None:
    old = (dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=seconds)).isoformat()
    st.update_job(jid, lambda r: r.update(heartbeat_at=old))


def test_a_job_whose_chunks_wait_for_workers_is_not_stale(tmp_path):
    st = Store(tmp_path)
    waiting = _running_job(st, chunks={"of": 4, "done": [0], "started": [0, 1]})
    lost = _running_job(st, chunks={"of": 4, "done": [0, 2, 3], "started": [0, 1, 2, 3]})
    plain = _running_job(st)
    for jid in (waiting, lost, plain):
        _aged(st, jid, 300)
    assert not is_stale(st.get_job(waiting), 120)
    assert is_stale(st.get_job(lost), 120) and is_stale(st.get_job(plain), 120)
    sent = []
    assert sweep_stale(st, stale_after=120, max_attempts=3, enqueue=sent.append) == {lost: "requeued",
                                                                                   plain: "requeued"}
    assert sorted(sent) == sorted([lost, plain]) and st.get_job(waiting)["status"] == "running"


def test_chunks_that_wait_too_long_are_sent_again_without_a_new_attempt(tmp_path):
    """A chunk message may be lost (a send that failed half-way, a broker restart): past chunk_wait the
    sweeper sends the job again, which re-sends the chunks not done; not an attempt, and once per wait."""
    st = Store(tmp_path)
    old = (dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=4000)).isoformat()
    jid = _running_job(st, chunks={"of": 3, "done": [0], "started": [0], "dispatched_at": old})
    fresh = _running_job(st, chunks={"of": 3, "done": [], "started": [], "dispatched_at": now()})
    _aged(st, jid, 4000)
    sent = []
    assert sweep_stale(st, stale_after=120, max_attempts=3, enqueue=sent.append,
                       chunk_wait=1800) == {jid: "chunks sent again"}
    assert sent == [jid] and st.get_job(jid)["attempts"] == 1 and st.get_job(jid)["status"] == "running"
    assert sweep_stale(st, stale_after=120, max_attempts=3, enqueue=sent.append, chunk_wait=1800) == {}
    assert st.get_job(fresh)["status"] == "running"


def test_a_chunk_sent_again_after_it_was_done_is_not_run_twice(tmp_path):
    from jobs.execute import execute_chunk
    st = Store(tmp_path)
    # the spec is not a valid job: running the chunk would raise, skipping it does not
    jid = _running_job(st, chunks={"of": 3, "done": [1], "started": [1], "dispatched_at": now()})
    assert execute_chunk(st, jid, 1, 3, heartbeat_seconds=1) == "running"
    assert st.get_job(jid)["chunks"]["done"] == [1]


def test_a_heartbeat_process_that_cannot_start_falls_back_to_a_thread(tmp_path, monkeypatch):
    """Something in the worker's folder that shadows a module does not reach the isolated child; a child that
    dies before saying ready is replaced by a thread, so the job still beats."""
    import jobs.heartbeat
    st = Store(tmp_path / "data")
    (tmp_path / "worker.py").write_text("raise SystemExit('a stray worker.py')\n")
    monkeypatch.chdir(tmp_path)
    jid = _running_job(st)
    hb = Heartbeat(st, jid, 0.1)
    assert not hb.fell_back.wait(1.0) and hb._proc.poll() is None     # the isolated child runs
    hb.set()
    monkeypatch.setattr(jobs.heartbeat, "LAUNCH", "raise SystemExit(3)")
    t0 = _beat(st, jid)
    hb = Heartbeat(st, jid, 0.1)
    try:
        assert hb.fell_back.wait(10) and hb._proc.poll() == 3
        time.sleep(0.5)
        assert _beat(st, jid) > t0
    finally:
        hb.set()
    last = _beat(st, jid)
    time.sleep(0.4)
    assert _beat(st, jid) == last                    # the thread stops with set() too


def test_a_redispatch_sends_only_chunks_never_started_and_a_failed_send_is_tried_again(tmp_path):
    from jobs.chunks import ChunkKind, Split
    from jobs.execute import _dispatch_chunks
    st = Store(tmp_path)
    jid = _running_job(st, chunks={"of": 4, "done": [0], "started": [0, 1], "dispatched_at": now()})
    sent = []
    assert _dispatch_chunks(st, st.get_job(jid), None, Split(ChunkKind.FRF, 4), lambda j, i, n, k: sent.append(i),
                            resend_started=False) == "running"
    assert sent == [2, 3]                   # chunk 1 runs: not sent twice
    sent.clear()
    assert _dispatch_chunks(st, st.get_job(jid), None, Split(ChunkKind.FRF, 4), lambda j, i, n, k: sent.append(i),
                            resend_started=True) == "running"
    assert sent == [1, 2, 3]                # a requeued job: its started chunks' workers are gone
    # the broker is down at the sweep: the mark is undone, and the next sweep sends it
    old = (dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=4000)).isoformat()
    st.update_job(jid, lambda r: r["chunks"].update(dispatched_at=old, started=[0]))

    def down(_):
        raise ConnectionError("broker down")
    assert sweep_stale(st, stale_after=120, max_attempts=3, enqueue=down, chunk_wait=1800) == {}
    assert st.get_job(jid)["chunks"]["dispatched_at"] == old
    out = []
    assert sweep_stale(st, stale_after=120, max_attempts=3, enqueue=out.append, chunk_wait=1800) == {
        jid: "chunks sent again"} and out == [jid]


def test_a_heartbeat_set_before_its_child_is_ready_does_not_fall_back_and_reaps_it(tmp_path):
    st = Store(tmp_path / "data")
    jid = _running_job(st)
    hb = Heartbeat(st, jid, 0.1)
    hb.set()                                          # at once: the child has not said ready yet
    hb._proc.wait(10)
    time.sleep(1.2)                                   # the watcher has looked again
    assert not hb.fell_back.is_set() and hb._proc.stdout.closed


def _launch(monkeypatch, code: str) -> None:
    import jobs.heartbeat
    monkeypatch.setattr(jobs.heartbeat, "LAUNCH", code)


def test_a_silent_child_is_killed_and_a_thread_beats(tmp_path, monkeypatch):
    st = Store(tmp_path / "data")
    jid = _running_job(st)
    _launch(monkeypatch, "import time; time.sleep(60)")
    monkeypatch.setattr(Heartbeat, "START_TIMEOUT", 0.5)
    t0 = _beat(st, jid)
    hb = Heartbeat(st, jid, 0.1)
    try:
        assert hb.fell_back.wait(10) and hb._proc.poll() is not None
        time.sleep(0.5)
        assert _beat(st, jid) > t0
    finally:
        hb.set()


def test_a_child_killed_while_it_beats_is_replaced_by_a_thread(tmp_path):
    st = Store(tmp_path / "data")
    jid = _running_job(st)
    hb = Heartbeat(st, jid, 0.1)
    try:
        t0 = _beat(st, jid)
        deadline = time.monotonic() + 10
        while _beat(st, jid) == t0:                   # the child beats
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(hb._proc.pid, signal.SIGKILL)
        assert hb.fell_back.wait(10)
        t1 = _beat(st, jid)
        time.sleep(0.5)
        assert _beat(st, jid) > t1
    finally:
        hb.set()


def test_a_child_that_does_not_end_after_set_is_killed(tmp_path, monkeypatch):
    st = Store(tmp_path / "data")
    jid = _running_job(st)
    _launch(monkeypatch, "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', "
                         "flush=True); time.sleep(60)")
    monkeypatch.setattr(Heartbeat, "STOP_TIMEOUT", 0.5)
    hb = Heartbeat(st, jid, 0.1)
    time.sleep(0.5)
    hb.set()
    assert hb._proc.wait(10) == -signal.SIGKILL and not hb.fell_back.is_set()
