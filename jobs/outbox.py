"""Reliable sending of job messages: the transactional outbox.

A job is recorded with its message *pending* in the same transaction (:meth:`jobs.store.Store.create_job_once`,
a requeue by the reaper). The message is sent after the commit and then marked *sent*; a start clears it.
What a crash or a lost broker leaves behind is sent again by :func:`resend_due` (the API's sweeper): a message
still pending (the process that recorded the job died before sending it), or sent long ago and never started
(a broker restarted without persistence). A second message of a job is harmless: a worker runs a job only
from ``queued`` or when the runner recorded for it has died, so no job runs to completion twice.
"""
from __future__ import annotations

import logging
from typing import Callable

from jobs.status import JobStatus, Outbox
from jobs.store import Change, Store, now

log = logging.getLogger("freefree.outbox")

Enqueue = Callable[[str], None]
# a pending message younger than this is being sent by the process that recorded it
PENDING_GRACE_SECONDS = 5.0
BROKER_UNAVAILABLE = "broker_unavailable"


def send(store: Store, job_id: str, enqueue: Enqueue) -> None:
    """Send the job's message (``enqueue`` raises when the broker is away) and mark it sent."""
    enqueue(job_id)
    store.mark_sent(job_id)


def resend_due(store: Store, enqueue: Enqueue, *, resend_after: float,
               pending_after: float = PENDING_GRACE_SECONDS) -> dict[str, str]:
    """Send what the outbox owes: {job id: "sent"}; stops at the first broker failure (next sweep)."""
    done = {}
    for jid in store.outbox_due(pending_after, resend_after):
        try:
            send(store, jid, enqueue)
        except Exception:  # noqa: BLE001 - the broker is down: the next sweep tries again
            log.exception("job %s: its message could not be sent", jid)
            break
        done[jid] = "sent"
    return done


def revive_for_retry(store: Store, job_id: str) -> tuple[dict | None, bool]:
    """A retry with the Idempotency-Key of ``job_id``: (record, must send). A job whose first submission
    failed because the broker was away is queued again (its message pending), unless retention expired it;
    a job still queued with its message pending (the first request died before sending) is sent by this
    request too."""
    rec = store.get_job(job_id)
    if rec is not None and rec["status"] == JobStatus.FAILED.value and not rec.get("started_at") \
            and not rec.get("expired_at") and (rec.get("error") or {}).get("code") == BROKER_UNAVAILABLE:
        rec = store.change_job(job_id, Change((JobStatus.FAILED.value,), {
            "status": JobStatus.QUEUED.value, "error": None, "finished_at": None, "outbox": Outbox.PENDING.value,
            "progress": {"stage": "queued", "fraction": 0.0}}, expect=(("error", rec["error"]),))).record
    return rec, rec is not None and rec["status"] == JobStatus.QUEUED.value and rec.get("outbox") == Outbox.PENDING.value


def fail_unsent(store: Store, job_id: str, kind: str) -> None:
    """The first send of a new job failed (the broker is away): the job fails with that reason, and is
    no longer owed a message (a retry with its Idempotency-Key queues it again)."""
    store.change_job(job_id, Change((JobStatus.QUEUED.value,), {
        "status": JobStatus.FAILED.value, "finished_at": now(), "outbox": None,
        "error": {"code": BROKER_UNAVAILABLE, "message": f"the job could not be queued ({kind})"}}))
