"""Progress for the portal (long-poll and server-sent events) and the stale-job sweeper."""
from __future__ import annotations

import datetime as dt
import json
import threading
import time
import uuid

import pytest

from tests.service.conftest import REDIS_DB, REDIS_HOST, REDIS_PORT, TERMINAL
from tests.service.test_api import upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]


def test_long_poll_waits_then_answers_a_change(make_client, beam_spec):
    c = make_client(queue="idle")
    jid = c.post("/v1/jobs", json=upload_spec(c, beam_spec)).json()["id"]
    t0 = time.monotonic()
    r = c.get(f"/v1/jobs/{jid}", params={"wait": 1})
    assert r.status_code == 200 and r.json()["status"] == "queued"
    assert 0.9 <= time.monotonic() - t0 < 5                 # nothing changed: the whole wait

    timer = threading.Timer(0.5, lambda: c.post(f"/v1/jobs/{jid}/cancel"))
    timer.start()
    t0 = time.monotonic()
    r = c.get(f"/v1/jobs/{jid}", params={"wait": 20})
    took = time.monotonic() - t0
    timer.join()
    assert r.json()["status"] == "cancelled" and 0.3 < took < 5, (took, r.json())

    t0 = time.monotonic()
    assert c.get(f"/v1/jobs/{jid}", params={"wait": 20}).json()["status"] == "cancelled"
    assert time.monotonic() - t0 < 2                         # terminal: at once
    assert c.get(f"/v1/jobs/{jid}", params={"wait": 31}).status_code == 422
    assert c.get("/v1/jobs/job_" + "0" * 32, params={"wait": 5}).status_code == 404


def test_events_stream_progress_until_the_result(make_client, redis_worker, beam_spec):
    c = make_client()
    jid = c.post("/v1/jobs", json=upload_spec(c, beam_spec)).json()["id"]
    events = []
    with c.stream("GET", f"/v1/jobs/{jid}/events") as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        block = {}
        for line in r.iter_lines():
            if not line:
                if block:
                    events.append(block)
                block = {}
            elif not line.startswith(":"):
                k, _, v = line.partition(": ")
                block[k] = v
    assert events and all(e["event"] == "status" for e in events)
    states = [json.loads(e["data"]) for e in events]
    assert [int(e["id"]) for e in events] == list(range(1, len(events) + 1))
    assert states[-1]["status"] == "succeeded" and states[-1]["progress"]["fraction"] == 1.0
    assert all(s["status"] not in TERMINAL for s in states[:-1])
    assert len({json.dumps([s["status"], s["progress"]]) for s in states}) == len(states)   # changes only
    assert c.get(f"/v1/jobs/{jid}/events").status_code == 200        # a finished job: one event, at once
    assert c.get("/v1/jobs/job_" + "0" * 32 + "/events").status_code == 404


def test_sweeper_requeues_or_fails_stale_jobs_without_polling(redis_env, tmp_path):
    """Nobody GETs the jobs: the API's background sweeper finds the stale heartbeats by itself."""
    import redis
    from fastapi.testclient import TestClient

    from service.main import create_app
    from jobs.settings import Settings
    queue = f"freefree-sweep-{uuid.uuid4().hex[:8]}"
    settings = Settings(_env_file=None, broker_url=redis_env["broker_url"], queue=queue, data_dir=tmp_path,
                        stale_after_seconds=5.0, sweep_seconds=0.2, max_attempts=3)
    app = create_app(settings)
    st = app.state.store
    old = (dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=60)).isoformat()

    def running(attempts: int, beat: str) -> str:
        jid = st.create_job("local", {"name": "x"})["id"]
        st.update_job(jid, lambda r: r.update(status="running", attempts=attempts, started_at=old, heartbeat_at=beat))
        return jid
    lost = running(1, old)
    spent = running(3, old)
    alive = running(1, dt.datetime.now(dt.timezone.utc).isoformat())
    r = redis.Redis(host=REDIS_HOST, port=REDIS_PORT, db=REDIS_DB)
    try:
        with TestClient(app):                     # lifespan: the sweeper runs
            t0 = time.monotonic()
            while st.get_job(lost)["status"] == "running" or st.get_job(spent)["status"] == "running":
                assert time.monotonic() - t0 < 10, (st.get_job(lost), st.get_job(spent))
                time.sleep(0.05)
            time.sleep(0.5)                       # a few more sweeps: nothing is requeued twice
        a, b, c = st.get_job(lost), st.get_job(spent), st.get_job(alive)
        assert a["status"] == "queued" and a["progress"]["stage"].startswith("requeued"), a
        assert b["status"] == "failed" and b["error"]["code"] == "attempts_exceeded", b
        assert "3 attempts" in b["error"]["message"] and b["finished_at"]
        assert c["status"] == "running", c
        msgs = r.lrange(queue, 0, -1)
        assert len(msgs) == 1 and lost in msgs[0].decode(), msgs       # one message, for the lost job
    finally:
        r.delete(queue)
