"""The sweeper's pass over the store (run by every API process, every ``sweep_interval`` seconds).

One pass reaps the running jobs whose worker stopped heartbeating (:func:`jobs.lifecycle.reap`), sends
again the chunks that waited too long and the messages the outbox owes, and removes
partial uploads left by a dead API process, delivers the webhooks that are due; with ``FREEFREE_RETENTION_DAYS`` it also expires old results and
deletes old records and unused matrices (:mod:`jobs.retention`). It reads the running and the queued-and-owed jobs only
(indexed): finished jobs cost a sweep nothing.
"""
from __future__ import annotations

import logging
from typing import Optional

from jobs import lifecycle, retention, webhooks
from jobs.chunks import chunks_overdue
from jobs.outbox import Enqueue, resend_due
from jobs.store import Store

log = logging.getLogger("freefree.sweep")


def sweep_stale(store: Store, *, stale_after: float, max_attempts: int, enqueue: Enqueue,
                chunk_wait: Optional[float] = None, resend_after: Optional[float] = None) -> dict[str, str]:
    """Reap every stale running job, (with ``chunk_wait``) send the overdue chunks of chunked jobs again and
    (with ``resend_after``) send what the outbox owes (:func:`jobs.outbox.resend_due`); return {job id:
    "requeued" | "failed" | "chunks sent again" | "sent"}."""
    done = {}
    for rec in store.running_jobs():
        if chunk_wait is not None and chunks_overdue(rec, chunk_wait):
            try:
                if lifecycle.redispatch_chunks(store, rec["id"], wait_limit=chunk_wait, enqueue=enqueue):
                    done[rec["id"]] = "chunks sent again"
            except Exception:  # noqa: BLE001 - the broker is down: the next sweep tries again
                log.exception("job %s: could not send its chunks again", rec["id"])
            continue
        if lifecycle.is_stale(rec, stale_after):
            what = lifecycle.reap(store, rec["id"], stale_after=stale_after, max_attempts=max_attempts,
                                  enqueue=enqueue)
            if what:
                done[rec["id"]] = what
    if resend_after is not None:
        done.update(resend_due(store, enqueue, resend_after=resend_after))
    return done


def sweep(store: Store, settings, enqueue: Enqueue) -> dict[str, str]:
    """One sweeper pass with the service's settings (:class:`jobs.settings.Settings`): partial uploads
    older than ``partial_upload_seconds`` removed, retention (``retention_days``: :func:`jobs.retention.sweep`),
    then :func:`sweep_stale`, then the webhooks that are due (:func:`jobs.webhooks.deliver_due`: a job's end
whose delivery a crash interrupted, or a failed delivery whose backoff passed)."""
    store.remove_partial_uploads(settings.partial_upload_seconds)
    retention.sweep(store, settings.retention_days)
    done = sweep_stale(store, stale_after=settings.stale_after_seconds, max_attempts=settings.max_attempts,
                       enqueue=enqueue, chunk_wait=settings.chunk_wait_seconds,
                       resend_after=settings.resend_after_seconds)
    done.update(webhooks.deliver_due(store, settings))
    return done
