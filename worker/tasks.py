"""The Celery task: one job id in, the job record and result in the store out.

The numbers come from :func:`worker.pipeline.run_job` (the one code path shared with ``freefree run``).
The task is idempotent (a redelivered job that has finished is not run again), counts its deliveries in
the job record (a job that kills its worker repeatedly ends as failed), heartbeats while it runs, and
honours cancellation between stages.
"""
from __future__ import annotations

import datetime as _dt
import logging
import os
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Optional

from celery import Celery
from celery.exceptions import SoftTimeLimitExceeded
from pydantic import ValidationError

from freefree.errors import InputError, SolverError
from schemas.spec import JobSpec, MatrixRef
from jobs.outbox import resend_due, send
from jobs.status import Outbox
from jobs.store import TERMINAL, Store, now, parse_time, runner_dead

log = logging.getLogger("freefree.worker")
CHUNK_TASK_NAME = "freefree.run_frf_chunk"


class JobCancelled(Exception):
    pass


def this_host() -> str:
    return socket.gethostname()


def this_runner() -> str:
    """The process that runs a job or chunk here, as "host/pid" (a redelivery checks whether it died)."""
    return f"{this_host()}/{os.getpid()}"


def store_resolver(store: Store, owner: str):
    from worker.pipeline import ResolvedInput

    def resolve(key: str, ref: MatrixRef) -> ResolvedInput:
        if ref.id is None:
            raise InputError(f"{key}: the service resolves matrices by id; a path ({ref.path!r}) "
                             "must be uploaded first")
        meta = store.get_matrix(ref.id)
        if meta is None or meta.get("owner") != owner:
            raise InputError(f"{key}: no uploaded matrix with id {ref.id!r} (deleted?)")
        return ResolvedInput(store.matrix_path(meta), meta["stored_format"], meta["sha256"])
    return resolve


def _fail(rec: dict, code: str, message: str) -> None:
    rec.update(status="failed", error={"code": code, "message": message}, finished_at=now())


class Heartbeat:
    """Beat the job record every ``seconds`` from a child process (:mod:`worker.heartbeat`: a thread would
    stall with every GIL-holding LAPACK call) until :meth:`set` is called or this process dies. If the child
    cannot be started, a thread beats instead, with a warning."""

    START_TIMEOUT = 20.0

    def __init__(self, store: Store, job_id: str, seconds: float):
        from worker.heartbeat import LAUNCH, READY, beat_once
        self._thread_stop: Optional[threading.Event] = None
        self._proc: Optional[subprocess.Popen] = None
        package_root = str(Path(__file__).resolve().parents[1])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-c", LAUNCH, package_root, str(store.root), job_id, repr(float(seconds))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, close_fds=True, text=True,
                env={**os.environ, "FREEFREE_DATABASE_URL": store.db.url})
            ready, _, _ = select.select([self._proc.stdout], [], [], self.START_TIMEOUT)
            line = self._proc.stdout.readline().strip() if ready else ""
            if line != READY:
                raise OSError(f"it did not start (said {line!r}, exit status {self._proc.poll()})")
        except OSError as exc:
            log.warning("job %s: heartbeat process not started (%s); beating from a thread", job_id, exc)
            if self._proc is not None:
                self._proc.kill()
                self._proc.wait()
            self._proc = None
            self._thread_stop = threading.Event()

            def beat(stop=self._thread_stop):
                while not stop.wait(seconds):
                    beat_once(store, job_id)
            threading.Thread(target=beat, name=f"heartbeat-{job_id}", daemon=True).start()

    def set(self) -> None:
        """Stop beating (the job ended here)."""
        if self._thread_stop is not None:
            self._thread_stop.set()
        if self._proc is not None:
            self._proc.stdin.close()
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._proc.stdout.close()


def _heartbeat(store: Store, job_id: str, seconds: float) -> Heartbeat:
    """Beat the job record every ``seconds`` until the returned heartbeat is ``set()``."""
    return Heartbeat(store, job_id, seconds)


def _progress(store: Store, job_id: str, report: bool):
    """A progress callback: it raises JobCancelled once the job is cancelled; with ``report`` it also
    records the stage (chunks of one job run side by side, so they only beat)."""
    def progress(stage: str, fraction: float):
        def upd(r):
            if r["status"] == "running":
                r.update(heartbeat_at=now(), **({"progress": {"stage": stage, "fraction": float(fraction)}}
                                                 if report else {}))
        r = store.update_job(job_id, upd)
        if r is None or r["status"] == "cancelled":
            raise JobCancelled()
    return progress


def _classified(fn: Callable[[], dict], job_id: str) -> tuple[Optional[dict], Optional[tuple[str, str]]]:
    """(result, None) or (None, (error code, message)); JobCancelled passes through."""
    try:
        return fn(), None
    except JobCancelled:
        raise
    except InputError as exc:
        return None, ("invalid_input", str(exc))
    except ValidationError as exc:
        return None, ("invalid_input", f"spec: {exc.errors()[0]['msg']}")
    except SolverError as exc:
        return None, ("solver_error", str(exc))
    except SoftTimeLimitExceeded:
        return None, ("time_limit", "the job ran past its time limit")
    except MemoryError:
        return None, ("out_of_memory", "the worker ran out of memory")
    except Exception as exc:  # noqa: BLE001 - a job must end with a record, not a traceback only
        log.exception("job %s failed", job_id)
        return None, ("internal_error", f"{type(exc).__name__}: {exc}")


def _finish(store: Store, job_id: str, result: Optional[dict], error: Optional[tuple[str, str]]) -> str:
    if error is None:
        try:
            store.put_result(job_id, result)
        except (OSError, ValueError, TypeError) as exc:     # disk full, a value JSON cannot hold
            log.exception("job %s: result not stored", job_id)
            error = ("internal_error", f"the result could not be stored ({type(exc).__name__}: {exc})")
    if error is None:

        def done(r):
            if r["status"] == "running":
                r.update(status="succeeded", finished_at=now(), progress={"stage": "done", "fraction": 1.0})
        return store.update_job(job_id, done)["status"]

    def failed(r):
        if r["status"] == "running":
            _fail(r, *error)
    return store.update_job(job_id, failed)["status"]


def store_cb_files(store: Store, owner: str, job_id: str, label: str, files: dict[str, str],
                   max_stored_bytes: int = 0) -> dict[str, dict]:
    """Store the files a reduce or liquid job wrote as the owner's matrices (moved into the store, described
    by the same inspector as uploads, tagged with the job as ``source_job``), within the owner's
    ``max_stored_bytes`` (0: no limit); key -> {"id", "name", "shape", "sha256"}."""
    from freefree.formats.matrices import sha256_file
    from worker.inspect import inspect_file
    size = sum(Path(p).stat().st_size for p in files.values())
    if max_stored_bytes and store.stored_bytes(owner) + size > max_stored_bytes:
        raise InputError(f"the job's {len(files)} matrices ({size} bytes) would take {owner!r} past the stored-"
                         f"bytes limit of {max_stored_bytes} (FREEFREE_MAX_STORED_BYTES); delete some matrices")
    refs = {}
    for key, name in files.items():
        path = Path(name)
        fmt = {".csv": "csv", ".npz": "npz"}.get(path.suffix, "npy")
        entry = inspect_file(path, fmt, f"{label} {key}", max_entries=1 << 62, out_prefix=path)[0]
        entry.pop("source")
        meta = store.add_matrix(owner, {**entry, "sha256": sha256_file(path), "upload_name": path.name,
                                        "source_job": job_id}, path, move=True)
        refs[key] = {"id": meta["id"], "name": meta["name"], "shape": meta["shape"], "sha256": meta["sha256"]}
    return refs


STORING_TYPES = ("reduce", "liquid")      # job types whose results are new stored matrices


def _run(store: Store, rec: dict, spec: JobSpec, max_frequencies: int, max_stored_bytes: int = 0) -> dict:
    """The job's result JSON; the matrices a reduce or liquid job writes become the owner's stored matrices
    (a redelivered run first drops those its lost run stored)."""
    from worker.pipeline import finish_stored, run_job, to_json_ready
    resolve, progress = store_resolver(store, rec["owner"]), _progress(store, rec["id"], True)
    if spec.type not in STORING_TYPES:
        return to_json_ready(run_job(spec, resolve, progress, max_frequencies=max_frequencies))
    work = store.uploads / f"{rec['id']}.out"
    shutil.rmtree(work, ignore_errors=True)
    store.drop_job_matrices(rec["owner"], rec["id"])
    try:
        result = run_job(spec, resolve, progress, output_dir=work)
        refs = store_cb_files(store, rec["owner"], rec["id"], spec.name, result["files"], max_stored_bytes)
        return to_json_ready(finish_stored(result, refs))
    finally:                     # on failure or cancellation execute() drops what was stored
        shutil.rmtree(work, ignore_errors=True)


def frf_chunks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's frequency response is split into (1: the job runs as one task)."""
    return spec.frf.chunks if spec.frf is not None and spec.frf.method == "direct" else 1


def execute(store: Store, job_id: str, *, max_attempts: int, heartbeat_seconds: float,
            max_frequencies: int = 10_000, dispatch_chunk: Optional[Callable[[str, int, int], None]] = None,
            max_stored_bytes: int = 0) -> str:
    """Run one job; return its final (or current) status. Celery-free, so tests may call it too.

    A direct FRF with ``frf.chunks`` = n > 1 and a ``dispatch_chunk`` is not run here: n chunk tasks are
    sent (:func:`execute_chunk`), and the last one to finish joins them into the result."""
    resend = {"started too": True}

    def start(rec):
        if rec["status"] in TERMINAL:
            return
        if store.result_path(job_id) is not None:     # a redelivery of a job whose result is stored
            rec.update(status="succeeded", finished_at=rec.get("finished_at") or now(),
                       progress={"stage": "done", "fraction": 1.0}, outbox=None)
            return
        if rec.get("chunks") and rec["status"] == "running":
            rec["heartbeat_at"] = now()      # chunks already sent: a re-dispatch, not a new attempt; the
            resend["started too"] = False    # started ones run (or go stale, and the job is requeued)
            return
        if rec["status"] == "running" and not runner_dead(rec.get("runner"), this_host()) and rec.get("runner"):
            return                           # a second message of a job running elsewhere (an outbox resend)
        if int(rec.get("attempts", 0)) >= max_attempts:
            _fail(rec, "attempts_exceeded",
                  f"the job was started {rec['attempts']} times and its worker was lost each time "
                  f"(killed, out of memory or time limit?); giving up after {max_attempts} attempts")
            return
        rec.update(status="running", started_at=now(), heartbeat_at=now(), error=None, runner=this_runner(),
                   attempts=int(rec.get("attempts", 0)) + 1, outbox=None,
                   progress={"stage": "starting", "fraction": 0.0})

    rec = store.update_job(job_id, start)
    if rec is None:
        log.warning("job %s: no such job record; dropping the message", job_id)
        return "unknown"
    if rec["status"] != "running" or (rec.get("runner") != this_runner() and not rec.get("chunks")):
        log.info("job %s: %s, not running it", job_id, rec["status"])
        return rec["status"]
    spec, error = _classified(lambda: JobSpec.model_validate(rec["spec"]), job_id)
    if error is None and dispatch_chunk is not None and frf_chunks_of(spec) > 1:
        return _dispatch_chunks(store, job_id, frf_chunks_of(spec), dispatch_chunk, resend["started too"])
    stop = _heartbeat(store, job_id, heartbeat_seconds)
    status = "cancelled"
    try:
        if error is None:
            result, error = _classified(lambda: _run(store, rec, spec, max_frequencies, max_stored_bytes), job_id)
        status = _finish(store, job_id, None if error else result, error)
        return status
    except JobCancelled:
        return status
    finally:
        stop.set()
        if status != "succeeded" and spec is not None and spec.type in STORING_TYPES:
            store.drop_job_matrices(rec["owner"], job_id)      # failed, cancelled or not stored


def _dispatch_chunks(store: Store, job_id: str, n: int, dispatch_chunk, resend_started: bool = True) -> str:
    """Send the chunks not done yet and leave the job running; when every chunk is done but the join was lost
    with its worker, join here. A first run or a requeued job (its chunks' workers lost) sends every chunk
    not done; a re-dispatch of a running job (chunks that waited too long) only those never started."""
    def mark(r):
        chunks = r.get("chunks") or {}
        done = sorted(set(chunks.get("done", [])))
        started = sorted(set(done) | (set() if resend_started else set(chunks.get("started", []))))
        r.update(chunks={"of": n, "done": done, "started": started, "dispatched_at": now()}, joining=False,
                 heartbeat_at=now(),
                 progress={"stage": f"frequency response: {len(done)} of {n} chunks", "fraction": len(done) / n})
    rec = store.update_job(job_id, mark)
    if len(rec["chunks"]["done"]) == n:
        return _join(store, job_id, n)
    for i in range(n):
        if i not in rec["chunks"]["started"]:
            dispatch_chunk(job_id, i, n)
    return "running"


def _join(store: Store, job_id: str, n: int) -> str:
    from worker.pipeline import join_chunks
    result, error = _classified(lambda: join_chunks([store.get_partial(job_id, i) for i in range(n)]), job_id)
    status = _finish(store, job_id, result, error)
    store.drop_partials(job_id)
    return status


def execute_chunk(store: Store, job_id: str, chunk: int, n: int, *, heartbeat_seconds: float,
                  max_frequencies: int = 10_000) -> str:
    """Solve chunk ``chunk`` of ``n`` of a job's direct FRF; the last chunk to finish joins the partial
    results (:func:`worker.pipeline.join_chunks`) and stores the job's result."""
    from worker.pipeline import run_job, to_json_ready

    claim = store.claim_chunk(job_id, chunk, this_runner(), this_host())
    rec = claim.record
    if not claim.run:
        # done, started by a runner that may still be alive (a copy sent again while the first waited),
        # or the job is no longer running
        return "unknown" if rec is None else rec["status"]
    if claim.retaken:
        log.warning("job %s chunk %d/%d: its earlier worker died; running it again", job_id, chunk + 1, n)
    stop = _heartbeat(store, job_id, heartbeat_seconds)
    try:
        spec = JobSpec.model_validate(rec["spec"])
        part, error = _classified(lambda: to_json_ready(run_job(
            spec, store_resolver(store, rec["owner"]), _progress(store, job_id, False),
            max_frequencies=max_frequencies, frf_chunk=(chunk, n))), job_id)
        if error is not None:
            store.drop_partials(job_id)
            return _finish(store, job_id, None, error)
        store.put_partial(job_id, chunk, part)
        state = {}

        def mark(r):
            chunks = r.get("chunks", {})
            done = sorted(set(chunks.get("done", [])) | {chunk})
            r["chunks"] = dict(chunks, of=n, done=done, started=sorted(set(chunks.get("started", [])) | {chunk}))
            state["last"] = r["status"] == "running" and len(done) == n and not r.get("joining")
            if state["last"]:
                r["joining"] = True
            if r["status"] == "running":
                r["progress"] = {"stage": f"frequency response: {len(done)} of {n} chunks", "fraction": len(done) / n}
        rec = store.update_job(job_id, mark)
        if not state["last"]:
            if rec["status"] == "cancelled":
                store.drop_partials(job_id)
            return rec["status"]
        return _join(store, job_id, n)
    except JobCancelled:
        store.drop_partials(job_id)
        return "cancelled"
    finally:
        stop.set()


def register(app: Celery):
    if "freefree.run_job" in app.tasks:
        return app.tasks["freefree.run_job"]

    @app.task(name="freefree.run_job", bind=True, ignore_result=True)
    def run_job_task(self, job_id: str) -> str:
        s = self.app.freefree_settings
        t0 = time.perf_counter()

        def dispatch(jid: str, i: int, n: int) -> None:
            self.app.send_task(CHUNK_TASK_NAME, args=[jid, i, n], queue=s.queue)
        status = execute(s.store(), job_id, max_attempts=s.max_attempts,
                         heartbeat_seconds=s.heartbeat_seconds, max_frequencies=s.max_frequencies,
                         dispatch_chunk=dispatch, max_stored_bytes=s.max_stored_bytes)
        log.info("job %s: %s in %.2f s", job_id, status, time.perf_counter() - t0)
        return status

    @app.task(name=CHUNK_TASK_NAME, bind=True, ignore_result=True)
    def run_chunk_task(self, job_id: str, chunk: int, n: int) -> str:
        s = self.app.freefree_settings
        t0 = time.perf_counter()
        status = execute_chunk(s.store(), job_id, chunk, n, heartbeat_seconds=s.heartbeat_seconds,
                               max_frequencies=s.max_frequencies)
        log.info("job %s chunk %d/%d: %s in %.2f s", job_id, chunk + 1, n, status, time.perf_counter() - t0)
        return status

    return run_job_task


# -- stale jobs: a running job whose worker vanished --------------------------------------------------
def heartbeat_age(rec: dict) -> Optional[float]:
    beat = parse_time(rec.get("heartbeat_at") or rec.get("started_at"))
    if beat is None:
        return None
    return (_dt.datetime.now(_dt.timezone.utc) - beat).total_seconds()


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


def redispatch_chunks(store: Store, job_id: str, *, wait_limit: float, enqueue: Callable[[str], None]) -> bool:
    """Send an overdue chunked job's message again (not a new attempt: the worker re-sends the chunks not
    done, :func:`_dispatch_chunks`); the check and the mark happen under the job's lock."""
    action = {}

    def mark(r):
        if chunks_overdue(r, wait_limit):
            action["before"] = (r["chunks"]["dispatched_at"], r.get("progress"))
            r["chunks"]["dispatched_at"] = now()
            r["progress"] = {"stage": "frequency-response chunks sent again (waited too long)",
                             "fraction": (r.get("progress") or {}).get("fraction", 0.0)}
    store.update_job(job_id, mark)
    if not action:
        return False
    try:
        enqueue(job_id)
    except Exception:
        # not sent (the broker is down): undo the mark, so that the next sweep tries again
        sent_at, progress = action["before"]

        def undo(r):
            if r.get("chunks"):
                r["chunks"]["dispatched_at"] = sent_at
                r["progress"] = progress
        store.update_job(job_id, undo)
        raise
    log.warning("job %s: its chunks waited past %.0f s; sent again", job_id, wait_limit)
    return True


def is_stale(rec: dict, stale_after: float) -> bool:
    """A running job whose worker stopped beating (lost): not a job whose chunks still wait for workers."""
    if rec.get("status") != "running" or chunks_waiting(rec):
        return False
    age = heartbeat_age(rec)
    return age is not None and age > stale_after


def reap_job(store: Store, job_id: str, *, stale_after: float, max_attempts: int,
             enqueue: Callable[[str], None]) -> Optional[str]:
    """If the job is running with a stale heartbeat, requeue it (``enqueue(job_id)`` sends the message
    again) or, when its deliveries reached ``max_attempts``, fail it. Return "requeued", "failed" or None.

    The check and the change happen under the job's lock, so several API processes sweeping the same
    store requeue a job once."""
    action = {}

    def change(r):
        if not is_stale(r, stale_after):
            return
        age = heartbeat_age(r)
        if int(r.get("attempts", 0)) >= max_attempts:
            _fail(r, "attempts_exceeded",
                  f"the job's worker stopped heartbeating ({age:.0f} s ago) on attempt {r.get('attempts')}; "
                  f"giving up after {max_attempts} attempts (killed, out of memory or time limit?)")
            action["done"] = "failed"
        else:
            r.update(status="queued", heartbeat_at=None, runner=None, outbox=Outbox.PENDING.value, sent_at=None,
                     progress={"stage": "requeued: its worker stopped heartbeating", "fraction": 0.0})
            action["done"] = "requeued"
    store.update_job(job_id, change)
    if action.get("done") == "requeued":
        log.warning("job %s: its worker stopped heartbeating; requeued", job_id)
        try:
            send(store, job_id, enqueue)
        except Exception:  # noqa: BLE001 - the broker is away: the outbox owes the message, the sweeper sends it
            log.exception("job %s: requeued, its message not sent yet", job_id)
    elif action.get("done") == "failed":
        log.warning("job %s: its worker stopped heartbeating; failed (attempt limit)", job_id)
    return action.get("done")


def sweep_stale(store: Store, *, stale_after: float, max_attempts: int, enqueue: Callable[[str], None],
                chunk_wait: Optional[float] = None, resend_after: Optional[float] = None) -> dict[str, str]:
    """Reap every stale running job in the store, (with ``chunk_wait``) send the overdue chunks of chunked
    jobs again and (with ``resend_after``) send what the outbox owes (:func:`jobs.outbox.resend_due`);
    return {job id: "requeued" | "failed" | "chunks sent again" | "sent"}. Reads the running and the
    queued-and-owed jobs only (indexed): finished jobs cost a sweep nothing."""
    done = {}
    for rec in store.running_jobs():
        if chunk_wait is not None and chunks_overdue(rec, chunk_wait):
            try:
                if redispatch_chunks(store, rec["id"], wait_limit=chunk_wait, enqueue=enqueue):
                    done[rec["id"]] = "chunks sent again"
            except Exception:  # noqa: BLE001 - the broker is down: the next sweep tries again
                log.exception("job %s: could not send its chunks again", rec["id"])
            continue
        if is_stale(rec, stale_after):
            what = reap_job(store, rec["id"], stale_after=stale_after, max_attempts=max_attempts, enqueue=enqueue)
            if what:
                done[rec["id"]] = what
    if resend_after is not None:
        done.update(resend_due(store, enqueue, resend_after=resend_after))
    return done
