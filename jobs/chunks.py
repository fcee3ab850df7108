"""A job split into chunks, each run by its own worker task, the last to finish joining them: which kind
of chunks, how many, and which of them still wait for a worker. Two kinds (:class:`ChunkKind`): a direct
frequency response split into chunks of its frequency grid (joined by :func:`jobs.runners.join_chunks`), and
the parts an analysis job reduces, one reduction a chunk (joined by assembling the system from the kept
reductions, :mod:`jobs.reductions`). Both go through the same record marks, claims, resends and join
(:mod:`jobs.lifecycle`, :func:`jobs.execute.execute_chunk`). Light: the API's sweeper reads it."""
from __future__ import annotations

import datetime as _dt
import enum
from dataclasses import dataclass

from jobs.clock import parse_time
from schemas.spec import JobSpec


class ChunkKind(str, enum.Enum):
    FRF = "frf"                        # chunk i of n of the frequency grid of a direct FRF
    REDUCTIONS = "reductions"          # the reduction of the i-th part the job reduces


@dataclass(frozen=True)
class Split:
    """How a job's work is split over worker tasks: ``n`` chunks of ``kind`` (n = 1: one task)."""
    kind: ChunkKind
    n: int


def frf_chunks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's frequency response is split into (1: the job runs as one task)."""
    return spec.frf.chunks if spec.frf is not None and spec.frf.method == "direct" else 1


def split_of(spec: JobSpec, parts: int, missing: int) -> Split:
    """The split of a job that reduces ``parts`` parts, ``missing`` of them not kept from an earlier job: a
    task per part (chunk i: the i-th of them in spec order; a kept one's task only takes it) when two or more
    are to be reduced now (the frequency response then runs in the task that assembles), else the
    frequency-response chunks of ``frf.chunks``."""
    if missing >= 2:
        return Split(ChunkKind.REDUCTIONS, parts)
    return Split(ChunkKind.FRF, frf_chunks_of(spec))


def chunk_kind(rec: dict) -> ChunkKind:
    """The kind of a chunked job's chunks, from its record."""
    return ChunkKind((rec.get("chunks") or {}).get("kind") or ChunkKind.FRF.value)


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
