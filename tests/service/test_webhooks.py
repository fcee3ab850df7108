"""Webhooks (``notify`` in a spec) against a real Redis, a real ``freefree worker`` process and a webhook
receiver this module starts on 127.0.0.1: one signed delivery per job end, refused hosts, retries, and a
crash between the end and the delivery."""
from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from tests.service.conftest import base_env, free_port, start, stop, wait_job
from tests.webhook_receiver import verify_delivery
from tests.service.test_api import upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

SECRET = "s3cret-for-tests"


def hook_settings(receiver) -> dict:
    return {"webhook_allow": f"127.0.0.1:{receiver.port}", "webhook_secrets": f"local:{SECRET}",
            "webhook_backoff_seconds": 0.2}


@pytest.fixture(scope="module")
def hook_worker(redis_env, data_dir, tmp_path_factory, receiver):
    """A ``freefree worker`` that may send webhooks to the receiver."""
    log = tmp_path_factory.mktemp("logs") / "worker.log"
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=redis_env["queue"],
                   **{f"FREEFREE_{k.upper()}": v for k, v in hook_settings(receiver).items()})
    proc = start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(data_dir), "--concurrency", "1"],
                 env, log)
    yield proc
    stop(proc)


def verify(headers: dict, body: bytes) -> dict:
    return verify_delivery(headers, body, SECRET)


def _sweep(client):
    from jobs.sweep import sweep
    app = client.app
    return sweep(app.state.store, app.state.settings, app.state.send_job)


def test_one_signed_delivery_when_a_job_succeeds(make_client, hook_worker, receiver, beam_spec):
    receiver.reset()
    c = make_client(**hook_settings(receiver))
    spec = {**upload_spec(c, beam_spec), "notify": {"url": receiver.url}}
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded"
    ((headers, body),) = receiver.wait_hits(1)
    doc = verify(headers, body)
    assert doc["id"] == job["id"] and doc["status"] == "succeeded" and doc["finished_at"] == job["finished_at"]
    assert set(doc) == set(c.get(f"/v1/jobs/{job['id']}").json())           # the status record, not the result
    assert "cases" not in doc
    _sweep(c)                                                                # nothing due: never sent twice
    time.sleep(0.5)
    assert len(receiver.hits) == 1
    (note,) = c.get(f"/v1/jobs/{job['id']}").json()["notifications"]
    assert note["attempt"] == 1 and note["status_code"] == 200 and note["error"] is None


def test_a_cancelled_job_is_delivered_once(make_client, receiver, beam_spec):
    receiver.reset()
    c = make_client(queue="idle", **hook_settings(receiver))
    jid = c.post("/v1/jobs", json={**upload_spec(c, beam_spec), "notify": {"url": receiver.url}}).json()["id"]
    assert c.get(f"/v1/jobs/{jid}").json()["notifications"] == []
    assert c.post(f"/v1/jobs/{jid}/cancel").json()["status"] == "cancelled"
    ((headers, body),) = receiver.wait_hits(1)
    assert verify(headers, body)["status"] == "cancelled"
    _sweep(c)
    assert len(receiver.hits) == 1


@pytest.mark.parametrize("url, host", [("http://example.com/hook", "example.com:80"),
                                       ("https://10.1.2.3:8443/x", "10.1.2.3:8443"),
                                       ("http://127.0.0.1:{other}/hook", "127.0.0.1:{other}")])
def test_a_host_not_allowed_is_refused_at_submission(make_client, receiver, beam_spec, url, host):
    receiver.reset()
    other = free_port()
    c = make_client(queue="idle", **hook_settings(receiver))
    r = c.post("/v1/jobs", json={**upload_spec(c, beam_spec), "notify": {"url": url.format(other=other)}})
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "webhook_host_not_allowed" and host.format(other=other) in r.json()["message"]
    assert receiver.hits == []


def test_no_secret_or_no_allow_list_refuses_notify(make_client, receiver, beam_spec):
    spec = upload_spec(make_client(queue="idle"), beam_spec)
    bare = make_client(queue="idle")                                         # default: no host allowed
    r = bare.post("/v1/jobs", json={**spec, "notify": {"url": receiver.url}})
    assert r.status_code == 422 and "127.0.0.1" in r.json()["message"]
    unsigned = make_client(queue="idle", webhook_allow=f"127.0.0.1:{receiver.port}")
    r = unsigned.post("/v1/jobs", json={**spec, "notify": {"url": receiver.url}})
    assert r.status_code == 422 and r.json()["code"] == "webhook_no_secret"


def test_a_failed_delivery_is_retried_and_both_attempts_recorded(make_client, receiver, beam_spec):
    receiver.reset()
    receiver.answers = [500]
    c = make_client(queue="idle", **hook_settings(receiver))
    jid = c.post("/v1/jobs", json={**upload_spec(c, beam_spec), "notify": {"url": receiver.url}}).json()["id"]
    c.post(f"/v1/jobs/{jid}/cancel")
    receiver.wait_hits(1)
    first = c.get(f"/v1/jobs/{jid}").json()["notifications"]
    assert [(n["attempt"], n["status_code"], n["error"]) for n in first] == [(1, 500, "HTTP 500")]
    t0 = time.monotonic()
    while len(receiver.hits) < 2:                                            # the sweeper, once the backoff passed
        assert time.monotonic() - t0 < 20
        _sweep(c)
        time.sleep(0.1)
    both = c.get(f"/v1/jobs/{jid}").json()["notifications"]
    assert [(n["attempt"], n["status_code"]) for n in both] == [(1, 500), (2, 200)]
    for headers, body in receiver.hits:
        assert verify(headers, body)["id"] == jid
    time.sleep(0.5)
    _sweep(c)
    assert len(receiver.hits) == 2


def test_an_end_whose_process_died_before_delivering_is_delivered_once_by_the_sweepers(
        make_client, receiver, beam_spec, data_dir):
    """The job ends (its webhook pending in the same transaction) in a process killed right after the
    commit; two sweepers at once, the receiver slow: exactly one delivery."""
    receiver.reset()
    receiver.delay = 0.5
    c = make_client(queue="idle", **hook_settings(receiver))
    jid = c.post("/v1/jobs", json={**upload_spec(c, beam_spec), "notify": {"url": receiver.url}}).json()["id"]
    code = ("import os, sys; from jobs.store import Store; from jobs import lifecycle; "
            f"lifecycle.cancel(Store(sys.argv[1]), {jid!r}); os.kill(os.getpid(), 9)")
    p = subprocess.run([sys.executable, "-c", code, str(data_dir)], env=base_env(), timeout=60)
    assert p.returncode == -9
    rec = c.app.state.store.get_job(jid)
    assert rec["status"] == "cancelled" and rec["notify_state"] == "pending" and receiver.hits == []
    threads = [threading.Thread(target=_sweep, args=(c,)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    ((headers, body),) = receiver.wait_hits(1)
    assert verify(headers, body)["status"] == "cancelled"
    _sweep(c)
    time.sleep(0.3)
    assert len(receiver.hits) == 1
    assert [n["status_code"] for n in c.get(f"/v1/jobs/{jid}").json()["notifications"]] == [200]
