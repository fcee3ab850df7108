"""The two Celery tasks: one job id (or one chunk of a chunked job: a share of its frequency response or of
its cases, or one of its parts' reductions) in, the record and the result in the store out. All of the work
is :mod:`jobs.execute`'s; a task only reads its settings, maps Celery's soft time limit and sends the chunk
messages of a chunked job (from the job's task, and from the chunk that ends a stage). The numerics are imported when a
task first runs, not with this module: the API imports it (through :mod:`worker.celery_app`) only to send
messages, and stays small."""
from __future__ import annotations

import logging
import time
from typing import Optional

from celery import Celery
from celery.exceptions import SoftTimeLimitExceeded

from jobs.status import TERMINAL

log = logging.getLogger("freefree.worker")
TASK_NAME = "freefree.run_job"
CHUNK_TASK_NAME = "freefree.run_frf_chunk"     # every kind of chunk (the name is older than the others)


def chunk_task_id(job_id: str, kind: str, chunk: int) -> str:
    """The Celery task id of a job's chunk (every message sent for it, resends included): what a cancel
    revokes."""
    return f"{job_id}.{kind}.{chunk}"


def _chunk_sender(app: Celery, queue: str):
    """The ``dispatch_chunk`` of :mod:`jobs.execute`: (job id, chunk, of n, kind) -> one chunk message on
    ``queue`` (a message without ``kind``, from an earlier release, runs as the job's current stage's)."""
    def dispatch(jid: str, i: int, n: int, kind: str) -> None:
        app.send_task(CHUNK_TASK_NAME, args=[jid, i, n], kwargs={"kind": kind}, queue=queue,
                      task_id=chunk_task_id(jid, kind, i))
    return dispatch


def register(app: Celery):
    """Register the tasks on ``app`` (once); the job task."""
    if TASK_NAME in app.tasks:
        return app.tasks[TASK_NAME]

    @app.task(name=TASK_NAME, bind=True, ignore_result=True)
    def run_job_task(self, job_id: str) -> str:
        from jobs.execute import execute
        from jobs.webhooks import deliver_quietly
        s = self.app.freefree_settings
        t0 = time.perf_counter()
        store = s.store()
        status = execute(store, job_id, max_attempts=s.max_attempts, heartbeat_seconds=s.heartbeat_seconds,
                         max_frequencies=s.max_frequencies, dispatch_chunk=_chunk_sender(self.app, s.queue),
                         max_stored_bytes=s.max_stored_bytes, time_limits=(SoftTimeLimitExceeded,))
        log.info("job %s: %s in %.2f s", job_id, status, time.perf_counter() - t0)
        if status in TERMINAL:
            deliver_quietly(store, s, job_id)     # its end is committed with the webhook pending
        return status

    @app.task(name=CHUNK_TASK_NAME, bind=True, ignore_result=True)
    def run_chunk_task(self, job_id: str, chunk: int, n: int, kind: Optional[str] = None) -> str:
        from jobs.execute import execute_chunk
        from jobs.webhooks import deliver_quietly
        s = self.app.freefree_settings
        t0 = time.perf_counter()
        store = s.store()
        status = execute_chunk(store, job_id, chunk, n, heartbeat_seconds=s.heartbeat_seconds,
                               max_frequencies=s.max_frequencies, time_limits=(SoftTimeLimitExceeded,),
                               dispatch_chunk=_chunk_sender(self.app, s.queue), kind=kind)
        log.info("job %s chunk %d/%d: %s in %.2f s", job_id, chunk + 1, n, status, time.perf_counter() - t0)
        if status in TERMINAL:
            deliver_quietly(store, s, job_id)     # the join ended the job
        return status

    return run_job_task
