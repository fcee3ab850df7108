"""Worker loss: a worker SIGKILLed mid-job, the job finishing on a second worker (SQLite and PostgreSQL
records); the attempt limit."""
from __future__ import annotations

import os
import signal
import sys
import time
import uuid

import numpy as np
import pytest

from tests.service.conftest import base_env, start, stop, wait_job

pytestmark = [pytest.mark.service, pytest.mark.timeout(150)]


@pytest.fixture
def slow_spec_ids(tmp_path):
    """A job of a few seconds: 1200 DOF, dense eigen solve, several cases."""
    from freefree.builders.beam2d import planar_beam
    from freefree.formats.matrices import write_dof_table
    n = 600
    b = planar_beam(n_elements=n, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    dense = lambda A: A.toarray() if hasattr(A, "toarray") else np.asarray(A)  # noqa: E731
    write_dof_table(tmp_path / "dofs.csv", b.dofs)
    np.save(tmp_path / "M.npy", dense(b.mass))
    np.save(tmp_path / "K.npy", dense(b.stiffness))
    return tmp_path, {"erd": {"components": [2, 6], "cset": [[1, 2], [n + 1, 2]]},
                      "eigen": {"n_modes": 10, "method": "dense"},
                      "cases": [{"name": f"case{i}"} for i in range(8)]}


def test_sigkilled_worker_job_finishes_on_second_worker(redis_env, database_url, tmp_path_factory, slow_spec_ids):
    from fastapi.testclient import TestClient

    from service.main import create_app
    from jobs.settings import Settings
    folder, spec = slow_spec_ids
    data = tmp_path_factory.mktemp("killdata")
    logs = tmp_path_factory.mktemp("killlogs")
    queue = f"freefree-kill-{uuid.uuid4().hex[:8]}"
    settings = Settings(_env_file=None, broker_url=redis_env["broker_url"], queue=queue, data_dir=data,
                        heartbeat_seconds=0.3, stale_after_seconds=3.0, database_url=database_url)
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=queue, FREEFREE_HEARTBEAT_SECONDS=0.3,
                   **({"FREEFREE_DATABASE_URL": database_url} if database_url else {}))
    cmd = [sys.executable, "-m", "cli.main", "worker", "--data-dir", str(data), "--concurrency", "1"]
    first = start(cmd, env, logs / "first.log")
    second = None
    try:
        with TestClient(create_app(settings)) as c:
            ids = {}
            for key, fname in (("dof_table", "dofs.csv"), ("mass", "M.npy"), ("stiffness", "K.npy")):
                r = c.post("/v1/matrices", files={"file": (fname, (folder / fname).read_bytes())})
                assert r.status_code == 201, r.text
                ids[key] = {"id": r.json()["matrices"][0]["id"]}
            jid = c.post("/v1/jobs", json={**spec, "model": ids}).json()["id"]
            t0 = time.monotonic()
            while True:                       # wait until the first worker is inside the eigen solves
                job = c.get(f"/v1/jobs/{jid}").json()
                if job["status"] == "running" and job["progress"]["stage"].startswith("case"):
                    break
                assert job["status"] in ("queued", "running"), job
                assert time.monotonic() - t0 < 60, job
                time.sleep(0.05)
            os.killpg(first.pid, signal.SIGKILL)        # the whole worker, parent and pool child
            first.wait(10)
            second = start(cmd, env, logs / "second.log")
            # nobody polls the job now: the API's sweeper sees the stale heartbeat and requeues it
            st, t0 = c.app.state.store, time.monotonic()
            while st.get_job(jid)["status"] not in ("succeeded", "failed", "cancelled"):
                assert time.monotonic() - t0 < 90, st.get_job(jid)
                time.sleep(0.1)
            job = wait_job(c, jid, timeout=5)
            assert job["status"] == "succeeded", job
            assert job["attempts"] == 2, job
            assert [a["outcome"] for a in st.attempts_of(jid)] == ["requeued", "succeeded"]
            assert len(c.get(f"/v1/jobs/{jid}/result").json()["cases"]) == 8
    finally:
        stop(first)
        if second is not None:
            stop(second)


def test_attempt_limit_fails_with_clear_error(tmp_path):
    from jobs.store import Store
    from jobs.execute import execute
    st = Store(tmp_path)
    rec = st.create_job("local", {"name": "x"})
    st.update_job(rec["id"], lambda r: r.update(attempts=3, status="running"))
    assert execute(st, rec["id"], max_attempts=3, heartbeat_seconds=1) == "failed"
    job = st.get_job(rec["id"])
    assert job["error"]["code"] == "attempts_exceeded" and "3 attempts" in job["error"]["message"]
    # idempotent: a redelivery of a finished job does not run it again
    assert execute(st, rec["id"], max_attempts=3, heartbeat_seconds=1) == "failed"
    assert st.get_job(rec["id"])["attempts"] == 3          # three starts, not four
    assert execute(st, "job_" + "0" * 32, max_attempts=3, heartbeat_seconds=1) == "unknown"
