"""Webhook bookkeeping on both record backends (SQLite and PostgreSQL): a job that ends with ``notify`` owes
exactly one delivery; of two deliverers exactly one claims it; a failed attempt is due again after its
backoff and both attempts are recorded; a deliverer that died with the claim leaves it due after its lease."""
from __future__ import annotations

import time


from jobs.clock import now
from jobs.settings import Settings
from jobs.webhooks import deliver, deliver_due
from tests.webhook_receiver import verify_delivery

SECRET = "records-secret"


def settings(receiver, tmp_path) -> Settings:
    return Settings(_env_file=None, data_dir=tmp_path / "data", webhook_allow=f"127.0.0.1:{receiver.port}",
                    webhook_secrets=f"alice:{SECRET}", webhook_backoff_seconds=0.2, webhook_timeout_seconds=5)


def ended_job(st, receiver) -> str:
    rec = st.create_job("alice", {"name": "hooked", "notify": {"url": receiver.url}})
    st.update_job(rec["id"], lambda r: {**r, "status": "succeeded", "finished_at": now()})
    return rec["id"]


def test_one_delivery_per_end_and_one_claim_of_two(store_factory, receiver, tmp_path):
    receiver.reset()
    a, b = store_factory(), store_factory()          # two processes on one database
    s = settings(receiver, tmp_path)
    jid = ended_job(a, receiver)
    assert jid in a.notifications_due()
    token = a.claim_notification(jid, 60.0)
    assert token is not None and b.claim_notification(jid, 60.0) is None     # the other one is refused
    assert deliver(b, s, jid) is None                                          # it holds no claim
    a.record_notification(jid, token, status_code=None, error="test: released", delivered=False,
                          retry_at=now())                                      # hand it back, due at once
    assert deliver(b, s, jid) == "delivered"
    ((headers, body),) = receiver.wait_hits(1)
    doc = verify_delivery(headers, body, SECRET)
    assert doc["id"] == jid and doc["status"] == "succeeded"
    assert deliver(a, s, jid) is None and deliver_due(a, s) == {}              # never sent twice
    time.sleep(0.3)
    assert len(receiver.hits) == 1
    notes = a.get_job(jid)["notifications"]
    assert [n["attempt"] for n in notes] == [1, 2] and notes[-1]["status_code"] == 200


def test_a_failed_attempt_is_retried_after_its_backoff(store_factory, receiver, tmp_path):
    receiver.reset()
    receiver.answers = [503]
    st, s = store_factory(), settings(receiver, tmp_path)
    jid = ended_job(st, receiver)
    assert deliver(st, s, jid) == "retry"
    assert deliver_due(st, s) == {}                  # not due before its backoff (0.2 s)
    time.sleep(0.3)
    assert deliver_due(st, s) == {jid: "webhook delivered"}
    assert len(receiver.wait_hits(2)) == 2
    notes = st.get_job(jid)["notifications"]
    assert [(n["status_code"], n["error"]) for n in notes] == [(503, "HTTP 503"), (200, None)]


def test_a_claim_whose_deliverer_died_is_due_after_its_lease(store_factory, receiver, tmp_path):
    receiver.reset()
    st, s = store_factory(), settings(receiver, tmp_path)
    jid = ended_job(st, receiver)
    assert st.claim_notification(jid, 0.3) is not None        # claimed, then its process "died"
    assert deliver_due(st, s) == {}
    time.sleep(0.4)
    assert deliver_due(st, s) == {jid: "webhook delivered"}
    assert len(receiver.wait_hits(1)) == 1
