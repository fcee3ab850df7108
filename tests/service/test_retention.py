"""Retention through the real service (``FREEFREE_RETENTION_DAYS``): a finished job's results, CSV and plot
answer 410 Gone once they expired, its status says so, the listing keeps it and its total until the record
goes; a live job's matrices stay, an unused old one goes. Aged with a manual clock (the sweep the API's
sweeper runs, called with it)."""
from __future__ import annotations

import copy
import sys
import time
import uuid

import pytest

from jobs import retention
from jobs.clock import ManualClock
from tests.service.conftest import base_env, start, stop, wait_job
from tests.service.test_api import upload, upload_spec
from tests.service.test_frf_api import FRF
from tests.service.test_listing import _pages

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

RESULTS = ("result", "frf/tip_acc.csv?case=dead", "frf/tip_acc.svg")
LONG_AGO = "2001-01-01T00:00:00.000000+00:00"


@pytest.fixture
def service(redis_env, database_url, tmp_path):
    """A worker process and two in-process APIs on one data directory and database (SQLite, PostgreSQL),
    retention 30 days: the first API runs its sweeper (every 0.5 s), the second sends to a queue no worker
    reads (its jobs stay queued)."""
    from fastapi.testclient import TestClient

    from jobs.settings import Settings
    from service.main import create_app
    queue = f"freefree-retention-{uuid.uuid4().hex[:8]}"
    common = dict(broker_url=redis_env["broker_url"], data_dir=tmp_path / "data", database_url=database_url,
                  retention_days=30)
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=queue,
                   **({"FREEFREE_DATABASE_URL": database_url} if database_url else {}))
    worker = start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(tmp_path / "data"),
                    "--concurrency", "1"], env, tmp_path / "worker.log")
    try:
        with TestClient(create_app(Settings(_env_file=None, queue=queue, sweep_seconds=0.5, **common))) as c:
            yield c, TestClient(create_app(Settings(_env_file=None, queue=queue + "-idle", **common)))
    finally:
        stop(worker)


def test_the_sweeper_expires_what_finished_long_ago(service):
    c, _ = service
    st = c.app.state.store
    jid = st.create_job("other", {"name": "ancient"})["id"]
    st.update_job(jid, lambda r: r.update(status="failed", finished_at=LONG_AGO, outbox=None,
                                          error={"code": "solver_error", "message": "long ago"}))
    t0 = time.monotonic()
    while st.get_job(jid)["expired_at"] is None:
        assert time.monotonic() - t0 < 20, st.get_job(jid)
        time.sleep(0.1)
    rec = st.get_job(jid)
    assert rec["status"] == "failed" and rec["expired_at"] > LONG_AGO and st.list_jobs("other")[1] == 1


def test_an_expired_jobs_results_are_410_and_its_record_goes_later(service, beam_spec, tmp_path):
    c, idle = service
    st = c.app.state.store
    spec = upload_spec(c, beam_spec)
    spec["frf"] = copy.deepcopy(FRF)
    r = c.post("/v1/jobs", json=spec, headers={"Idempotency-Key": "retention-1"})
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"])
    assert job["status"] == "succeeded" and job["expired_at"] is None, job
    for what in RESULTS:
        assert c.get(f"/v1/jobs/{job['id']}/{what}").status_code == 200, what
    r = idle.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    waiting = r.json()["id"]
    (tmp_path / "d.csv").write_text("grid,component,x,y,z\n1,2,0,0,0\n")
    r = upload(c, tmp_path / "d.csv")
    assert r.status_code == 201, r.text
    unused = r.json()["matrices"][0]["id"]
    ids, totals = _pages(c, "/v1/jobs", "jobs", limit=1)
    assert ids == [waiting, job["id"]] and totals == {2}

    clock = ManualClock()
    clock.advance(days=30, seconds=60)
    swept = retention.sweep(st, c.app.state.settings.retention_days, clock=clock)
    assert swept.expired == [job["id"]] and swept.matrices == [unused] and swept.deleted == []
    status = c.get(f"/v1/jobs/{job['id']}").json()
    assert status["status"] == "succeeded" and status["expired_at"] == clock()
    assert status["finished_at"] == job["finished_at"]
    for what in RESULTS:
        r = c.get(f"/v1/jobs/{job['id']}/{what}")
        assert r.status_code == 410, (what, r.text)
        assert r.json() == {"code": "expired", "message": f"the results of job {job['id']} expired at {clock()} "
                            "and were deleted: a finished job keeps them for 30 days (FREEFREE_RETENTION_DAYS)"}
    ids, totals = _pages(c, "/v1/jobs", "jobs", limit=1)
    assert ids == [waiting, job["id"]] and totals == {2}
    listed = c.get("/v1/jobs", params={"status": "succeeded"}).json()
    assert listed["total"] == 1 and [(j["id"], j["expired_at"]) for j in listed["jobs"]] == [(job["id"], clock())]
    assert c.get(f"/v1/matrices/{unused}").status_code == 404
    for ref in spec["model"].values():                  # the queued job's matrices
        for mid in ([ref["id"]] if "id" in ref else [v["id"] for v in ref.values()]):
            assert c.get(f"/v1/matrices/{mid}").json()["id"] == mid
    assert c.get(f"/v1/jobs/{waiting}").json()["expired_at"] is None

    clock.advance(days=30, seconds=60)
    swept = retention.sweep(st, 30, clock=clock)
    assert swept.deleted == [job["id"]] and swept.expired == [] and swept.matrices == []
    r = c.get(f"/v1/jobs/{job['id']}")
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    assert c.get(f"/v1/jobs/{job['id']}/result").status_code == 404
    ids, totals = _pages(c, "/v1/jobs", "jobs", limit=1)
    assert ids == [waiting] and totals == {1}
    assert c.get("/v1/jobs", params={"status": "succeeded"}).json() == {
        "jobs": [], "total": 0, "limit": 50, "offset": 0, "next_page_token": None}
    assert st.idempotent_job("local", "retention-1") is None
