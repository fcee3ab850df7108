"""A direct frequency response split into chunks of the frequency grid, solved by separate worker tasks:
how many chunks a job has and which of them still wait for a worker (the join of their partial results is
:func:`jobs.runners.join_chunks`). Light: the API's sweeper reads it."""
from __future__ import annotations

import datetime as _dt

from jobs.clock import parse_time
from schemas.spec import JobSpec


def frf_chunks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's frequency response is split into (1: the job runs as one task)."""
    return spec.frf.chunks if spec.frf is not None and spec.frf.method == "direct" else 1


def chunks_waiting(rec: dict) -> bool:
    """A job split into frequency-response chunks with some chunk not started yet: it waits in the queue
    for a worker (as a queued job does), and nobody beats for it until that chunk starts."""
    chunks = rec.get("chunks") or {}
    if "started" not in chunks:
        return False
    return len(set(chunks["started"]) | set(chunks.get("done", []))) < int(chunks.get("of", 0))


def chunks_overdue(rec: dict, wait_limit: float) -> bool:
    """Chunks still waiting ``wait_limit`` seconds after they were sent: one may have been lost (a send that
    failed half-way, a broker restart without persistence), so they are sent again."""
    if rec.get("status") != "running" or not chunks_waiting(rec):
        return False
    sent = parse_time(rec["chunks"].get("dispatched_at"))
    return sent is not None and (_dt.datetime.now(_dt.timezone.utc) - sent).total_seconds() > wait_limit
