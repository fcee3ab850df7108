"""The lifecycle of a job: its transitions as plain functions over the store.

::

    queued --start--> running --succeed--> succeeded
       ^                 |  \\--fail-----> failed
       |                 |   \\--cancel---> cancelled   (also from queued)
       +----requeue------+  (reap: the heartbeat went stale; past max_attempts the reap fails it)

Each transition is decided on the record as read, then applied as one conditional change
(:class:`jobs.store.Change`: only while the status, the attempt and the fields it was decided on still
hold). A change that lost a race is decided again on the new record, so a redelivered task, a cancel
racing a finish and two reapers each end in one consistent record.
"""
from __future__ import annotations

import datetime as _dt
import enum
import logging
import shutil
from dataclasses import dataclass
from typing import Any, Callable, Optional

from jobs.chunks import ChunkKind, Split, chunk_kind, chunks_overdue, chunks_waiting
from jobs.clock import now, parse_time
from jobs.outbox import Enqueue, send
from jobs.status import ACTIVE, STORING_TYPES, TERMINAL, JobStatus, Outbox
from jobs.store import Change, Changed, Store, chunk_progress, runner_dead

log = logging.getLogger("freefree.lifecycle")

QUEUED, RUNNING = JobStatus.QUEUED.value, JobStatus.RUNNING.value
_RACES = 8          # a change decided again this many times at most (each retry follows another's change)
DONE_PROGRESS = {"stage": "done", "fraction": 1.0}


@dataclass(frozen=True)
class Decision:
    """The change a record calls for, and what the caller is to do once it applied (``then``)."""
    change: Change
    then: Any = None


@dataclass(frozen=True)
class Decided:
    outcome: Changed
    then: Any = None

    @property
    def applied(self) -> bool:
        return self.outcome.applied

    @property
    def record(self) -> Optional[dict]:
        return self.outcome.record


def _decide_and_apply(store: Store, job_id: str, decide: Callable[[dict], Optional[Decision]]) -> Decided:
    """Read the record, ``decide`` the change it calls for (None: none), apply it; decided again when
    another change came first. ``applied`` is False when no change was called for."""
    for _ in range(_RACES):
        rec = store.get_job(job_id)
        decision = None if rec is None else decide(rec)
        if decision is None:
            return Decided(Changed(rec, False))
        done = store.change_job(job_id, decision.change)
        if done.applied:
            return Decided(done, decision.then)
    return Decided(Changed(store.get_job(job_id), False))


# -- start ----------------------------------------------------------------------------------------
class StartAction(enum.Enum):
    RUN = "run"                        # this delivery runs the job
    DISPATCH_CHUNKS = "dispatch"       # chunks were sent already: send those not started (not a new attempt)
    SKIP = "skip"                      # finished, running elsewhere, or failed at the attempt limit


@dataclass(frozen=True)
class Started:
    action: StartAction
    record: Optional[dict]


def start(store: Store, job_id: str, *, runner: str, host: str, max_attempts: int) -> Started:
    """A delivered job message takes the job: from queued, or from running when the runner recorded for it
    died on this host (a killed pool child). A job whose result is stored is marked succeeded instead
    (a redelivery after the worker died between storing and recording); one whose deliveries reached
    ``max_attempts`` fails."""
    def decide(rec: dict) -> Optional[Decision]:
        n = int(rec.get("attempts") or 0)
        if rec["status"] in TERMINAL:
            return None
        if store.result_path(job_id) is not None:
            return Decision(Change(ACTIVE, {"status": JobStatus.SUCCEEDED.value, "progress": DONE_PROGRESS,
                                            "finished_at": rec.get("finished_at") or now(), "outbox": None}),
                            StartAction.SKIP)
        if rec.get("chunks") and rec["status"] == RUNNING:
            return Decision(Change((RUNNING,), {"heartbeat_at": now()}, attempt=n), StartAction.DISPATCH_CHUNKS)
        if rec["status"] == RUNNING and rec.get("runner") and not runner_dead(rec.get("runner"), host):
            return None                        # a second message of a job running elsewhere (an outbox resend)
        if n >= max_attempts:
            return Decision(_failure(rec["status"], n, "attempts_exceeded",
                                     f"the job was started {n} times and its worker was lost each time (killed, out "
                                     f"of memory or time limit?); giving up after {max_attempts} attempts"),
                            StartAction.SKIP)
        return Decision(Change((QUEUED, RUNNING), {
            "status": RUNNING, "started_at": now(), "heartbeat_at": now(), "error": None, "runner": runner,
            "attempts": n + 1, "outbox": None, "progress": {"stage": "starting", "fraction": 0.0}},
            attempt=n, expect=(("runner", rec.get("runner")),)), StartAction.RUN)

    done = _decide_and_apply(store, job_id, decide)
    return Started(done.then if done.applied else StartAction.SKIP, done.record)


# -- while it runs --------------------------------------------------------------------------------
def record_progress(store: Store, job_id: str, stage: Optional[str] = None, fraction: float = 0.0) -> Optional[str]:
    """Beat a running job (and, with ``stage``, record its progress); return its status (None: unknown)."""
    values: dict = {"heartbeat_at": now()}
    if stage is not None:
        values["progress"] = {"stage": stage, "fraction": float(fraction)}
    done = store.change_job(job_id, Change((RUNNING,), values))
    return None if done.record is None else done.record["status"]


# -- the ends ---------------------------------------------------------------------------------------
def _failure(status: str, attempt: Optional[int], code: str, message: str) -> Change:
    return Change((status,), {"status": JobStatus.FAILED.value, "error": {"code": code, "message": message},
                              "finished_at": now()}, attempt=attempt)


def succeed(store: Store, job_id: str) -> str:
    """A running job's result is stored: it succeeded. Return the status it ends in (a job cancelled
    meanwhile stays cancelled)."""
    done = store.change_job(job_id, Change((RUNNING,), {"status": JobStatus.SUCCEEDED.value, "finished_at": now(),
                                                        "progress": DONE_PROGRESS}))
    return done.record["status"] if done.record else "unknown"


def fail(store: Store, job_id: str, code: str, message: str) -> str:
    """A running job failed with ``code`` (invalid_input, solver_error, ...); the status it ends in."""
    done = store.change_job(job_id, _failure(RUNNING, None, code, message))
    return done.record["status"] if done.record else "unknown"


def cancel(store: Store, job_id: str) -> Changed:
    """Cancel a queued or running job (a running one stops at its next progress report, or when its
    processes are terminated); the record as it stands (a finished job is left as it is) and whether this
    call cancelled it."""
    return store.change_job(job_id, Change(ACTIVE, {
        "status": JobStatus.CANCELLED.value, "finished_at": now(),
        "error": {"code": "cancelled", "message": "cancelled by the client"}}))


def drop_unfinished_files(store: Store, rec: dict) -> None:
    """What a job that ended without a result may have left, dropped: its chunks' partial results, its
    mode-shape downloads, its work folder and the matrices a reduce or liquid job stored. For a cancelled
    job whose worker process was terminated (:func:`worker.celery_app.job_stopper`): that process's own
    clean-up never ran."""
    store.drop_partials(rec["id"])
    store.drop_shapes(rec["id"])
    shutil.rmtree(store.uploads / f"{rec['id']}.out", ignore_errors=True)
    if (rec.get("spec") or {}).get("type") in STORING_TYPES:
        store.drop_job_matrices(rec["owner"], rec["id"])


# -- lost workers ---------------------------------------------------------------------------------
def heartbeat_age(rec: dict) -> Optional[float]:
    """Seconds since the job's last heartbeat (or its start); None if it has neither."""
    beat = parse_time(rec.get("heartbeat_at") or rec.get("started_at"))
    if beat is None:
        return None
    return (_dt.datetime.now(_dt.timezone.utc) - beat).total_seconds()


def is_stale(rec: dict, stale_after: float) -> bool:
    """A running job whose worker stopped beating (lost): not a job whose chunks still wait for workers."""
    if rec.get("status") != RUNNING or chunks_waiting(rec):
        return False
    age = heartbeat_age(rec)
    return age is not None and age > stale_after


def reap(store: Store, job_id: str, *, stale_after: float, max_attempts: int, enqueue: Enqueue) -> Optional[str]:
    """A running job with a stale heartbeat is requeued (its message pending in the outbox, then sent) or,
    when its deliveries reached ``max_attempts``, failed. Return "requeued", "failed" or None."""
    def decide(rec: dict) -> Optional[Decision]:
        if not is_stale(rec, stale_after):
            return None
        n, beat = int(rec.get("attempts") or 0), (("heartbeat_at", rec.get("heartbeat_at")),)
        if n >= max_attempts:
            failure = _failure(RUNNING, n, "attempts_exceeded",
                               f"the job's worker stopped heartbeating ({heartbeat_age(rec):.0f} s ago) on attempt "
                               f"{n}; giving up after {max_attempts} attempts (killed, out of memory or time limit?)")
            return Decision(Change(failure.when, failure.values, n, beat))
        return Decision(Change((RUNNING,), {
            "status": QUEUED, "heartbeat_at": None, "runner": None, "outbox": Outbox.PENDING.value, "sent_at": None,
            "progress": {"stage": "requeued: its worker stopped heartbeating", "fraction": 0.0}},
            attempt=n, expect=beat))

    done = _decide_and_apply(store, job_id, decide)
    if not done.applied:
        return None
    if done.record["status"] == JobStatus.FAILED.value:
        log.warning("job %s: its worker stopped heartbeating; failed (attempt limit)", job_id)
        return "failed"
    log.warning("job %s: its worker stopped heartbeating; requeued", job_id)
    try:
        send(store, job_id, enqueue)
    except Exception:  # noqa: BLE001 - the broker is away: the outbox owes the message, the sweeper sends it
        log.exception("job %s: requeued, its message not sent yet", job_id)
    return "requeued"


# -- chunks (frequency-response chunks, one reduction per part, or case tasks; stage by stage) -------
def mark_chunks_sent(store: Store, job_id: str, split: Split, resend_started: bool) -> Optional[dict]:
    """Record that the job's ``split.n`` chunks (of ``split.kind``) not done are being sent; a first run or a
    requeued job (its chunks' workers lost) sends every chunk not done, a re-dispatch of a running job
    (chunks that waited too long) only those never started. The record as it now stands."""
    def decide(rec: dict) -> Decision:
        chunks = rec.get("chunks") or {}
        done = sorted(set(chunks.get("done", [])))
        started = sorted(set(done) | (set() if resend_started else set(chunks.get("started", []))))
        return Decision(_chunks_sent(rec, split, done, started))
    return _decide_and_apply(store, job_id, decide).record


def _chunks_sent(rec: dict, split: Split, done: list[int], started: list[int]) -> Change:
    """The change that records a running job's ``split`` as sent now, with ``done`` and ``started`` chunks
    (expecting the chunks ``rec`` holds, so that a change in between decides again)."""
    kind = split.kind.value
    return Change((RUNNING,), {
        "chunks": {"of": split.n, "done": done, "started": started, "dispatched_at": now(), "kind": kind},
        "joining": False, "heartbeat_at": now(), "progress": chunk_progress(len(done), split.n, kind)},
        expect=(("chunks", rec.get("chunks")),))


def begin_stage(store: Store, job_id: str, after: ChunkKind, split: Split) -> Optional[dict]:
    """Record that a running job whose chunks of kind ``after`` are all done goes on to the ``split.n``
    chunks of its next stage (none of them started; their messages are sent next); the record, or None when
    the job is not in that state (another delivery moved it on, or it ended)."""
    def decide(rec: dict) -> Optional[Decision]:
        chunks = rec.get("chunks") or {}
        if chunk_kind(rec) is not after or len(set(chunks.get("done", []))) != int(chunks.get("of", -1)):
            return None
        return Decision(_chunks_sent(rec, split, [], []))

    done = _decide_and_apply(store, job_id, decide)
    return done.record if done.applied else None


def redispatch_chunks(store: Store, job_id: str, *, wait_limit: float, enqueue: Enqueue) -> bool:
    """Send an overdue chunked job's message again (not a new attempt: the worker re-sends the chunks not
    started, :func:`mark_chunks_sent`); if the broker is down the mark is undone, so the next sweep tries again."""
    def decide(rec: dict) -> Optional[Decision]:
        if not chunks_overdue(rec, wait_limit):
            return None
        undo = {"chunks": rec["chunks"], "progress": rec["progress"]}
        return Decision(Change((RUNNING,), {
            "chunks": {**rec["chunks"], "dispatched_at": now()},
            "progress": {"stage": f"{chunk_kind(rec).value} chunks sent again (waited too long)",
                         "fraction": (rec.get("progress") or {}).get("fraction", 0.0)}},
            expect=(("chunks", rec["chunks"]),)), undo)

    done = _decide_and_apply(store, job_id, decide)
    if not done.applied:
        return False
    try:
        enqueue(job_id)
    except Exception:
        store.change_job(job_id, Change((RUNNING,), done.then, expect=(("chunks", done.record["chunks"]),)))
        raise
    log.warning("job %s: its chunks waited past %.0f s; sent again", job_id, wait_limit)
    return True
