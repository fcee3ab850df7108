"""The Celery application, configured from :mod:`jobs.settings`.

With ``FREEFREE_BROKER_URL`` unset the broker is Celery's ``filesystem://`` transport in folders under the
data directory and the result backend is SQLite (``db+sqlite://``): one machine, no server. With
``FREEFREE_BROKER_URL=redis://...`` any number of ``freefree worker`` processes share the queue.
Job records and results live in :mod:`jobs.store`, not in the result backend. This module is the one the
API imports from worker/: it builds the app the messages go through (:func:`make_celery`, :func:`job_sender`).
"""
from __future__ import annotations

import logging
import time
from typing import Callable, Optional

from celery import Celery

from jobs.chunks import chunk_kind
from jobs.lifecycle import drop_unfinished_files
from jobs.outbox import Enqueue
from jobs.settings import Settings, get_settings
from jobs.store import Store
from worker.tasks import TASK_NAME, chunk_task_id, register

log = logging.getLogger("freefree.worker")
STOP_GRACE_SECONDS = 2.0        # from a cancel's revoke to the clean-up of what the terminated processes left


def broker_config(settings: Settings) -> dict:
    data = settings.data_path
    if settings.embedded:
        folder = data / "broker" / "queue"
        control = data / "broker" / "control"
        for d in (folder, control):
            d.mkdir(parents=True, exist_ok=True)
        return {"broker_url": "filesystem://",
                "broker_transport_options": {"data_folder_in": str(folder), "data_folder_out": str(folder),
                                             "control_folder": str(control), "store_processed": False,
                                             "polling_interval": 0.2},
                "result_backend": settings.result_backend or f"db+sqlite:///{data / 'celery-results.sqlite'}"}
    return {"broker_url": settings.broker_url,
            # longer than the hard limit: a job still running is never handed to a second worker
            "broker_transport_options": {"visibility_timeout": settings.job_time_limit + 600},
            "result_backend": settings.result_backend}


def make_celery(settings: Optional[Settings] = None) -> Celery:
    settings = settings or get_settings()
    app = Celery("freefree")
    app.conf.update(
        **broker_config(settings),
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        result_accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        task_acks_on_failure_or_timeout=True,
        worker_prefetch_multiplier=1,
        task_soft_time_limit=settings.job_soft_time_limit,
        task_time_limit=settings.job_time_limit,
        task_default_queue=settings.queue,
        task_ignore_result=True,          # results live in the freefree store
        task_track_started=False,
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=5,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        enable_utc=True,
    )
    app.freefree_settings = settings
    register(app)
    return app


def job_stopper(app: Celery) -> Callable[[Store, dict], None]:
    """``stop(store, record)`` for a job just cancelled: its job task and the chunk tasks of its stage are revoked
    with ``terminate`` (SIGTERM to the pool process running one, which its pool replaces), so that the
    worker is free at once rather than when the job's work would have reached its next progress report (a
    liquid's condensation or an eigen solve reports none for minutes); STOP_GRACE_SECONDS later the files
    such a process left are dropped (:func:`jobs.lifecycle.drop_unfinished_files`). A process killed so is
    one of the crashes the store is written to survive; a message of the job delivered later runs nothing
    (the record says cancelled, and the workers drop revoked ids). A broker that cannot broadcast leaves the
    job to stop at its next progress report, which cleans up after itself.

    Celery's documentation warns that terminate signals the process, which may have moved on to another
    task between the revoke's send and its arrival; a job killed so by mistake is redelivered (its record
    still running) and loses one of its attempts, nothing else."""
    def stop(store: Store, rec: dict) -> None:
        ids = [rec["id"]]
        if (rec.get("chunks") or {}).get("of"):
            kind = chunk_kind(rec).value
            ids += [chunk_task_id(rec["id"], kind, i) for i in range(int(rec["chunks"]["of"]))]
        try:
            app.control.revoke(ids, terminate=True, signal="SIGTERM")
        except Exception as exc:  # noqa: BLE001 - the broker away: the job stops at its next report
            log.warning("job %s: its tasks could not be revoked (%s: %s); it stops at its next progress report",
                        rec["id"], type(exc).__name__, exc)
            return
        time.sleep(STOP_GRACE_SECONDS)          # the terminated processes gone, what they left goes
        drop_unfinished_files(store, rec)
    return stop


def job_sender(app: Celery) -> Enqueue:
    """The one way a job's message is sent (the API's submissions, the sweeper's requeues and resends):
    ``send(job_id)``, retried briefly, raising when the broker cannot be reached."""
    queue = app.freefree_settings.queue

    def send(job_id: str) -> None:
        app.send_task(TASK_NAME, args=[job_id], task_id=job_id, queue=queue, retry=True,
                      retry_policy={"max_retries": 2, "interval_start": 0.2, "interval_step": 0.5,
                                    "interval_max": 1.0})
    return send


