"""A job split into chunks, each run by its own worker task, the last to finish joining them: which kind
of chunks, how many, and which of them still wait for a worker. Three kinds (:class:`ChunkKind`): a direct
frequency response split into chunks of its frequency grid (joined by :func:`jobs.runners.join_chunks`); the
parts an analysis job reduces, one reduction a chunk (joined by assembling the system from the kept
reductions, :mod:`jobs.reductions`); and an analysis job's cases split over ``case_tasks`` tasks (joined by
:func:`jobs.runners.join_case_chunks`). A job that reduces its parts side by side and splits its cases runs
in two stages: the reductions, then the cases (:func:`stage_after`). Every kind goes through the same record
marks, claims, resends and join (:mod:`jobs.lifecycle`, :func:`jobs.execute.execute_chunk`). Light: the API's
sweeper reads it."""
from __future__ import annotations

import datetime as _dt
import enum
from dataclasses import dataclass

from jobs.clock import parse_time
from schemas.spec import JobSpec


class ChunkKind(str, enum.Enum):
    FRF = "frf"                        # chunk i of n of the frequency grid of a direct FRF
    REDUCTIONS = "reductions"          # the reduction of the i-th part the job reduces
    CASES = "cases"                    # the i-th share of an analysis job's cases (:func:`cases_of_chunk`)


@dataclass(frozen=True)
class Split:
    """How a job's work is split over worker tasks: ``n`` chunks of ``kind`` (n = 1: one task)."""
    kind: ChunkKind
    n: int


def frf_chunks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's frequency response is split into (1: the job runs as one task)."""
    return spec.frf.chunks if spec.frf is not None and spec.frf.method == "direct" else 1


def case_tasks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's cases are split into (1: the cases run in one task)."""
    return getattr(spec, "case_tasks", 1)


def split_of(spec: JobSpec, parts: int, missing: int) -> Split:
    """The split of a job that reduces ``parts`` parts, ``missing`` of them not kept from an earlier job: a
    task per part (chunk i: the i-th of them in spec order; a kept one's task only takes it) when two or more
    are to be reduced now, or one and the cases are split (so that the case tasks do not each reduce it); the
    cases then run in the task that assembles, or in the stage after (:func:`stage_after`). Else the case
    tasks of ``case_tasks``, else the frequency-response chunks of ``frf.chunks``."""
    if missing >= 2 or (missing == 1 and case_tasks_of(spec) > 1):
        return Split(ChunkKind.REDUCTIONS, parts)
    if case_tasks_of(spec) > 1:
        return Split(ChunkKind.CASES, case_tasks_of(spec))
    return Split(ChunkKind.FRF, frf_chunks_of(spec))


def stage_after(spec: JobSpec, kind: ChunkKind) -> Split | None:
    """The chunks a job sends once every chunk of ``kind`` is done, or None (the last of them joins): the
    case tasks after the reductions."""
    if kind is ChunkKind.REDUCTIONS and case_tasks_of(spec) > 1:
        return Split(ChunkKind.CASES, case_tasks_of(spec))
    return None


def cases_of_chunk(n_cases: int, chunk: int, n: int) -> range:
    """The case indices (in spec order) that case task ``chunk`` of ``n`` analyses: consecutive shares whose
    sizes differ by at most one, the larger ones first."""
    size, extra = divmod(n_cases, n)
    start = chunk * size + min(chunk, extra)
    return range(start, start + size + (chunk < extra))


def chunk_kind(rec: dict) -> ChunkKind:
    """The kind of a chunked job's chunks, from its record."""
    return ChunkKind((rec.get("chunks") or {}).get("kind") or ChunkKind.FRF.value)


def chunks_waiting(rec: dict) -> bool:
    """A job split into chunks (of its current stage) with some chunk not started yet: it waits in the
    queue for a worker (as a queued job does), and nobody beats for it until that chunk starts."""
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
