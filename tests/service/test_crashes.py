"""Crashes with real processes, on SQLite and on PostgreSQL: a real ``freefree serve`` SIGKILLed during a
burst of 40 submissions with their records committed and their sends hanging, then the retries; a Redis restarted with and without persistence while jobs
wait in it; a worker's pool process SIGKILLed inside an FRF chunk. No job is lost, none runs to completion
twice (each job has exactly one attempt, and it succeeded)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import pytest

from jobs.store import Store
from tests.service.conftest import TERMINAL, base_env, free_port, start, stop, wait_ready
from tests.service.test_api import upload, upload_spec

pytestmark = [pytest.mark.service, pytest.mark.slow, pytest.mark.timeout(300)]


def _db_env(database_url) -> dict:
    return {"FREEFREE_DATABASE_URL": database_url} if database_url else {}


def _serve(root: Path, port: int, env: dict, log: str) -> tuple[subprocess.Popen, str]:
    proc = start([sys.executable, "-m", "cli.main", "serve", "--port", str(port), "--data-dir", str(root / "data")],
                 env, root / log)
    url = f"http://127.0.0.1:{port}"
    wait_ready(url, proc, root / log, timeout=60)
    return proc, url


def _worker(root: Path, env: dict, log: str, concurrency: int = 1) -> subprocess.Popen:
    return start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(root / "data"), "--concurrency",
                  str(concurrency)], env, root / log)


def _wait_all(st: Store, ids, timeout: float) -> dict[str, dict]:
    t0 = time.monotonic()
    while True:
        recs = {j: st.get_job(j) for j in ids}
        if all(r["status"] in TERMINAL for r in recs.values()):
            return recs
        assert time.monotonic() - t0 < timeout, {j: (r["status"], r["outbox"]) for j, r in recs.items()
                                                 if r["status"] not in TERMINAL}
        time.sleep(0.2)


def _ran_once(st: Store, recs: dict[str, dict]) -> None:
    """Every job succeeded on its one start: no job lost, none run to completion twice."""
    bad = {j: r["status"] for j, r in recs.items() if r["status"] != "succeeded"}
    assert not bad, bad
    runs = {j: [(a["attempt"], a["outcome"]) for a in st.attempts_of(j)] for j in recs}
    assert all(v == [(1, "succeeded")] for v in runs.values()), {j: v for j, v in runs.items() if v != [(1, "succeeded")]}


class StallingProxy:
    """A TCP relay in front of Redis that can stall: once ``stall`` is set, nothing more is relayed, so
    the API's sends hang after their job records are committed (the crash window the outbox closes)."""

    def __init__(self, target_port: int):
        self.port, self.target = free_port(), target_port
        self.stall = threading.Event()
        self.server = socket.create_server(("127.0.0.1", self.port))
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target))
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    def _pipe(self, a, b):
        try:
            while data := a.recv(65536):
                while self.stall.is_set():
                    time.sleep(0.05)
                b.sendall(data)
        except OSError:
            pass

    def close(self):
        self.server.close()


@pytest.mark.parametrize("keyed", [True, False], ids=["with-keys", "without-keys"])
def test_api_sigkilled_in_a_burst_of_submissions_loses_no_job(redis_env, database_url, tmp_path, beam_spec, keyed):
    """40 concurrent submissions; after the third 202 the broker stalls (the sends that follow hang with
    their records committed) and the API is SIGKILLed. A new API process: with Idempotency-Keys every
    submission is retried (a record cut off before its send is sent by its retry); without keys nobody
    retries and the sweeper sends what the outbox owes. Every recorded job runs exactly once."""
    queue = f"freefree-burst-{uuid.uuid4().hex[:8]}"
    proxy = StallingProxy(6379)
    db = redis_env["broker_url"].rpartition("/")[2]
    common = dict(FREEFREE_QUEUE=queue, FREEFREE_SWEEP_SECONDS=1, **_db_env(database_url))
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], **common)
    serve, url = _serve(tmp_path, free_port(), base_env(FREEFREE_BROKER_URL=f"redis://127.0.0.1:{proxy.port}/{db}",
                                                       **common), "serve1.log")
    worker = None
    try:
        with httpx.Client(base_url=url, timeout=30) as c:
            spec = upload_spec(c, beam_spec)
            spec["eigen"] = {"n_modes": 4}
        keys = [f"burst-{i}" for i in range(40)]
        accepted, lock = [], threading.Lock()
        go = threading.Barrier(len(keys) + 1)

        def post(key):
            go.wait()
            try:
                r = httpx.post(url + "/v1/jobs", json=spec, headers={"Idempotency-Key": key} if keyed else {},
                               timeout=60)
            except httpx.HTTPError:
                return                                   # cut off by the kill
            with lock:
                if r.status_code == 202:
                    accepted.append(r.json()["id"])
                    if len(accepted) == 3:
                        proxy.stall.set()
        threads = [threading.Thread(target=post, args=(k,)) for k in keys]
        for t in threads:
            t.start()
        go.wait()
        st = Store(tmp_path / "data", database_url)
        t0 = time.monotonic()
        def pending() -> int:                            # committed records whose send hangs behind the stall
            return sum(r["outbox"] == "pending" for r in st.iter_jobs())
        # a send whose reply came back just before the stall may still be marking its record sent: kill only
        # when five records are pending half a second after the stall, so that they all hang behind it
        stalled_at = None
        while stalled_at is None or time.monotonic() - stalled_at < 0.5 or pending() < 5:
            assert time.monotonic() - t0 < 60, (len(accepted), sum(1 for _ in st.iter_jobs()), pending())
            if stalled_at is None and proxy.stall.is_set():
                stalled_at = time.monotonic()
            time.sleep(0.01)
        os.killpg(serve.pid, signal.SIGKILL)
        serve.wait(10)
        for t in threads:
            t.join(60)
        proxy.close()
        before = {r["id"]: r["outbox"] for r in st.iter_jobs()}
        unsent = sum(v == "pending" for v in before.values())
        assert unsent >= 5, before                         # the kill did land inside the window
        worker = _worker(tmp_path, env, "worker.log", concurrency=2)
        serve, url = _serve(tmp_path, free_port(), env, "serve2.log")
        if keyed:
            ids = {}
            for key in keys:                               # the clients retry with their keys
                r = httpx.post(url + "/v1/jobs", json=spec, headers={"Idempotency-Key": key}, timeout=30)
                assert r.status_code == 202, r.text
                ids[key] = r.json()["id"]
            assert len(set(ids.values())) == 40 and set(before) <= set(ids.values())
            jobs = set(ids.values())
        else:
            jobs = set(before)
        assert set(accepted) <= jobs
        recs = _wait_all(st, jobs, timeout=200)
        _ran_once(st, recs)
        assert httpx.get(url + "/v1/jobs", params={"limit": 1}).json()["total"] == len(jobs)
    finally:
        stop(serve)
        if worker is not None:
            stop(worker)


class OwnRedis:
    """A redis-server of this test's own (never the shared one), to kill and restart."""

    def __init__(self, folder: Path, persistent: bool):
        self.folder, self.port = folder, free_port()
        self.persist = ["--appendonly", "yes", "--appendfsync", "always"] if persistent else \
            ["--appendonly", "no"]
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.proc = subprocess.Popen(["redis-server", "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
                                      "--dir", str(self.folder), *self.persist],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        while True:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        return
            except OSError:
                pass
            assert time.monotonic() - t0 < 10, "redis-server did not start"
            time.sleep(0.05)

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)


@pytest.mark.parametrize("persistent", [True, False], ids=["persistent", "not-persistent"])
def test_redis_restart_loses_no_queued_job(database_url, tmp_path, beam_spec, persistent):
    """Four jobs wait in Redis (no worker yet); Redis is SIGKILLed and restarted (its queue kept, or
    empty); a worker starts: the outbox sends again what never started, and each job runs once."""
    if subprocess.run(["which", "redis-server"], capture_output=True).returncode:
        pytest.skip("no redis-server")
    redis = OwnRedis(tmp_path, persistent)
    redis.start()
    env = base_env(FREEFREE_BROKER_URL=redis.url, FREEFREE_QUEUE="freefree", FREEFREE_SWEEP_SECONDS=0.5,
                   FREEFREE_RESEND_AFTER_SECONDS=3, **_db_env(database_url))
    serve, url = _serve(tmp_path, free_port(), env, "serve.log")
    worker = None
    try:
        with httpx.Client(base_url=url, timeout=30) as c:
            spec = upload_spec(c, beam_spec)
            spec["eigen"] = {"n_modes": 4}
            ids = []
            for _ in range(4):
                r = c.post("/v1/jobs", json=spec)
                assert r.status_code == 202, r.text
                ids.append(r.json()["id"])
        st = Store(tmp_path / "data", database_url)
        assert all(st.get_job(j)["outbox"] == "sent" for j in ids)
        redis.kill()
        time.sleep(1.0)                          # the sweeper meets a broker that is away
        redis.start()
        worker = _worker(tmp_path, env, "worker.log")
        recs = _wait_all(st, ids, timeout=120)
        _ran_once(st, recs)
    finally:
        stop(serve)
        if worker is not None:
            stop(worker)
        if redis.proc.poll() is None:
            redis.kill()


@pytest.fixture
def slow_frf_ids(tmp_path):
    """A 1200-DOF beam and a direct FRF over 200 points in two chunks (about a second each here)."""
    from freefree.builders.beam2d import planar_beam
    from freefree.formats.matrices import write_dof_table
    n = 600
    b = planar_beam(n_elements=n, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    folder = tmp_path / "slow"
    folder.mkdir()
    write_dof_table(folder / "dofs.csv", b.dofs)
    import scipy.io
    import scipy.sparse as sp
    scipy.io.mmwrite(folder / "M.mtx", sp.csr_matrix(b.mass))
    scipy.io.mmwrite(folder / "K.mtx", sp.csr_matrix(b.stiffness))
    spec = {"erd": {"components": [2, 6], "cset": [[1, 2], [n + 1, 2]]}, "eigen": {"n_modes": 6},
            "cases": [{"name": "free"}],
            "frf": {"frequencies": {"start": 1.0, "stop": 200.0, "count": 200}, "method": "direct", "chunks": 2,
                    "damping": {"structural": 0.02}, "excitation": [{"dof": [n + 1, 2]}],
                    "outputs": [{"name": "tip", "dof": [n + 1, 2]}]}}
    return folder, spec


def test_a_chunk_whose_pool_process_is_killed_runs_again_at_once(redis_env, database_url, tmp_path, slow_frf_ids):
    """The pool process inside an FRF chunk is SIGKILLed; Celery hands the chunk's message back and the
    redelivery runs it again at once (its recorded runner is dead), not after the stale sweep (300 s here),
    and without a new attempt. Each chunk holds 3 s once claimed (the test hook), so that the kill lands
    inside one however fast the machine solves it."""
    folder, spec = slow_frf_ids
    queue = f"freefree-chunk-{uuid.uuid4().hex[:8]}"
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=queue,
                   FREEFREE_STALE_AFTER_SECONDS=300, FREEFREE_HEARTBEAT_SECONDS=0.5, FREEFREE_HOLD_AT="chunk-claimed:3",
                   **_db_env(database_url))
    serve, url = _serve(tmp_path, free_port(), env, "serve.log")
    worker = _worker(tmp_path, env, "worker.log")
    try:
        with httpx.Client(base_url=url, timeout=30) as c:
            ids = {}
            for key, fname in (("dof_table", "dofs.csv"), ("mass", "M.mtx"), ("stiffness", "K.mtx")):
                r = upload(c, folder / fname)
                assert r.status_code == 201, r.text
                ids[key] = {"id": r.json()["matrices"][0]["id"]}
            r = c.post("/v1/jobs", json={**spec, "model": ids})
            assert r.status_code == 202, r.text
            jid = r.json()["id"]
        st = Store(tmp_path / "data", database_url)
        from jobs import tables
        from sqlalchemy import select
        t0 = time.monotonic()
        while True:                                  # the first chunk is running: its runner is recorded
            with st.db.reading() as conn:
                row = conn.execute(select(tables.chunks).where(tables.chunks.c.job_id == jid,
                                                               tables.chunks.c.state == "started")).first()
            if row is not None and row.runner:
                break
            assert time.monotonic() - t0 < 90, st.get_job(jid)
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(int(row.runner.rpartition("/")[2]), signal.SIGKILL)
        killed_at = time.monotonic()
        recs = _wait_all(st, [jid], timeout=120)
        assert recs[jid]["status"] == "succeeded", recs[jid]
        assert recs[jid]["attempts"] == 1
        assert time.monotonic() - killed_at < 100                         # not the stale sweep
        assert "its earlier worker died; running it again" in (tmp_path / "worker.log").read_text()
        result = httpx.get(f"{url}/v1/jobs/{jid}/result").json()
        assert len(result["cases"][0]["frf"]["frequency_hz"]) == 200
        assert np.all(np.isfinite(result["cases"][0]["frf"]["outputs"][0]["magnitude"]))
    finally:
        stop(serve)
        stop(worker)
