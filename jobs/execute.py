"""Running one delivered job or chunk message: the worker's side of the lifecycle, free of Celery.

:func:`execute` takes a job (:func:`jobs.lifecycle.start`), runs it (:func:`jobs.runners.run_job`) with a
heartbeat beside it, stores its result and records how it ended; a job split into chunks (a direct
frequency response with ``frf.chunks`` = n; an analysis with two or more parts to reduce, or one and its
cases split: one chunk per part; an analysis with ``case_tasks`` = n; :mod:`jobs.chunks`) is sent as chunk
messages instead (:func:`execute_chunk`), and the last chunk to finish joins them, or sends the chunks of
the job's next stage (the case tasks after the reductions). The Celery tasks of :mod:`worker.tasks` only
call these two functions.
"""
from __future__ import annotations

import contextlib
import logging
import os
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional
from urllib.parse import quote

from pydantic import ValidationError

from freefree.errors import InputError, SolverError
from jobs import lifecycle
from jobs.chunks import ChunkKind, Split, case_tasks_of, chunk_kind, chunks_waiting, split_of, stage_after
from jobs.inputs import input_sha256, store_resolver
from jobs.lifecycle import StartAction
from jobs.reductions import KeptReductions, Reductions
from jobs.runners import join_case_chunks, join_chunks, run_job, to_json_ready
from jobs.status import STORING_TYPES, JobStatus
from jobs.store import Store
from jobs.stored import finish_stored, store_cb_files
from jobs.translate import part_hashes, parts_reduced_in_job, reduce_job_part, reduction_key
from schemas.spec import JobSpec, parse_spec

log = logging.getLogger("freefree.worker")

DispatchChunk = Callable[[str, int, int, str], None]     # (job id, chunk, of n, kind): send one chunk message


class JobCancelled(Exception):
    pass


class TimeLimit(Exception):
    """Raised into a running job when it passed its soft time limit (the worker maps its queue's own
    exception to this one)."""


def this_host() -> str:
    return socket.gethostname()


def this_runner() -> str:
    """The process that runs a job or chunk here, as "host/pid" (a redelivery checks whether it died)."""
    return f"{this_host()}/{os.getpid()}"


class Heartbeat:
    """Beat the job record every ``seconds`` from a child process (:mod:`jobs.heartbeat`: a thread would
    stall with every GIL-holding LAPACK call) until :meth:`set` is called (a beat under way may still land)
    or this process dies. The child starts beside the job's work, not before it (its interpreter's start-up
    is most of a short chunk's overhead): a watcher thread waits for its "ready", and if the child dies
    first or says something else, says nothing within ``START_TIMEOUT``, or dies of anything but the end of
    its job later, beats from that thread instead, with a warning (``fell_back``). After :meth:`set` the
    watcher gives the child ``STOP_TIMEOUT`` seconds to end (a beat stuck on an unreachable database) before
    it kills it, and reaps it."""

    START_TIMEOUT = 20.0
    STOP_TIMEOUT = 5.0

    def __init__(self, store: Store, job_id: str, seconds: float):
        from jobs.heartbeat import LAUNCH
        self._stopped = threading.Event()
        self.fell_back = threading.Event()
        self._proc: Optional[subprocess.Popen] = None
        package_root = str(Path(__file__).resolve().parents[1])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-c", LAUNCH, package_root, str(store.root), job_id, repr(float(seconds))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, close_fds=True, text=True,
                env={**os.environ, "FREEFREE_DATABASE_URL": store.db.url})
        except OSError as exc:
            log.warning("job %s: heartbeat process not started (%s); beating from a thread", job_id, exc)
            target = self._beat_here
        else:
            target = self._watch
        threading.Thread(target=target, args=(store, job_id, seconds), name=f"heartbeat-{job_id}",
                         daemon=True).start()

    def _watch(self, store: Store, job_id: str, seconds: float) -> None:
        from jobs.heartbeat import READY
        proc = self._proc
        ready, _, _ = select.select([proc.stdout], [], [], self.START_TIMEOUT)
        line = proc.stdout.readline().strip() if ready else ""
        if line != READY and not self._stopped.is_set():
            log.warning("job %s: heartbeat process did not start (said %r, exit status %s); beating from a "
                        "thread", job_id, line, proc.poll())
            proc.kill()
            proc.wait()
            proc.stdout.close()
            self._beat_here(store, job_id, seconds)
            return
        while proc.poll() is None and not self._stopped.wait(1.0):
            pass
        if self._stopped.is_set():            # set() closed its standard input: it ends by itself
            try:
                proc.wait(self.STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()
        if proc.returncode != 0 and not self._stopped.is_set():
            log.warning("job %s: heartbeat process died (exit status %s); beating from a thread", job_id,
                        proc.returncode)
            self._beat_here(store, job_id, seconds)

    def _beat_here(self, store: Store, job_id: str, seconds: float) -> None:
        from jobs.heartbeat import beat_once
        self.fell_back.set()
        while not self._stopped.wait(seconds):
            beat_once(store, job_id)

    def set(self) -> None:
        """Stop beating (the job ended here); the child ends by itself once its standard input closes."""
        self._stopped.set()
        if self._proc is not None:
            with contextlib.suppress(OSError):
                self._proc.stdin.close()


def _progress(store: Store, job_id: str, report: bool):
    """A progress callback: it raises JobCancelled once the job is no longer running; with ``report`` it
    also records the stage and beats, else it only reads the status (chunks of one job run side by side and
    their heartbeats beat for them: no write, no fsync)."""
    def progress(stage: str, fraction: float) -> None:
        if report:
            status = lifecycle.record_progress(store, job_id, stage, fraction)
        else:
            status = (store.get_job(job_id) or {}).get("status")
        if status != JobStatus.RUNNING.value:
            raise JobCancelled()
    return progress


def _classified(fn: Callable[[], dict], job_id: str,
                time_limits: tuple[type[BaseException], ...] = ()) -> tuple[Optional[dict], Optional[tuple[str, str]]]:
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
    except (TimeLimit, *time_limits):
        return None, ("time_limit", "the job ran past its time limit")
    except MemoryError:
        return None, ("out_of_memory", "the worker ran out of memory")
    except Exception as exc:  # noqa: BLE001 - a job must end with a record, not a traceback only
        log.exception("job %s failed", job_id)
        return None, ("internal_error", f"{type(exc).__name__}: {exc}")


def _finish(store: Store, job_id: str, result: Optional[dict], error: Optional[tuple[str, str]]) -> str:
    """Store the result and record success, or record the failure; the status the job ends in."""
    if error is None:
        try:
            store.put_result(job_id, result)
        except (OSError, ValueError, TypeError) as exc:     # disk full, a value JSON cannot hold
            log.exception("job %s: result not stored", job_id)
            error = ("internal_error", f"the result could not be stored ({type(exc).__name__}: {exc})")
    if error is None:
        return lifecycle.succeed(store, job_id)
    return lifecycle.fail(store, job_id, *error)


def shapes_sink(store: Store, job_id: str):
    """Mode-shape downloads stored beside the job's result, served at ``/v1/jobs/{id}/shapes?case=NAME``."""
    def put(index: int, case: str, blob: bytes) -> dict:
        store.put_shapes(job_id, index, blob)
        return {"download": f"/v1/jobs/{job_id}/shapes?case={quote(case)}"}
    return put


def _run(store: Store, rec: dict, spec: JobSpec, max_frequencies: int, max_stored_bytes: int = 0,
         reused: Optional[dict[str, bool]] = None) -> dict:
    """The job's result JSON; the matrices a reduce or liquid job writes become the owner's stored matrices
    (a redelivered run first drops those its lost run stored). The parts an analysis job reduces are taken
    from the owner's kept reductions where their keys are kept, and kept otherwise (``reused``: what the
    tasks that reduced them side by side found, :class:`jobs.reductions.KeptReductions`)."""
    resolve, progress = store_resolver(store, rec["owner"]), _progress(store, rec["id"], True)
    if spec.type not in STORING_TYPES:
        kept = KeptReductions(Reductions(store), rec["owner"], rec["id"], reused or {})
        return to_json_ready(run_job(spec, resolve, progress, max_frequencies=max_frequencies,
                                     shapes_sink=shapes_sink(store, rec["id"]), reduce=kept))
    work = store.uploads / f"{rec['id']}.out"
    shutil.rmtree(work, ignore_errors=True)
    store.drop_job_matrices(rec["owner"], rec["id"])
    try:
        result = run_job(spec, resolve, progress, output_dir=work)
        refs = store_cb_files(store, rec["owner"], rec["id"], spec.name, result["files"], max_stored_bytes)
        return to_json_ready(finish_stored(result, refs))
    finally:                     # on failure or cancellation execute() drops what was stored
        shutil.rmtree(work, ignore_errors=True)


def _reduction_keys(store: Store, rec: dict, spec: JobSpec) -> dict[str, str]:
    """Part name -> reduction key of the parts the job reduces (from the inputs' recorded hashes)."""
    sha256_of = input_sha256(spec, store_resolver(store, rec["owner"]))
    return {name: reduction_key(spec, name, part_hashes(spec, name, sha256_of)) for name in parts_reduced_in_job(spec)}


def _split(store: Store, rec: dict, spec: JobSpec) -> Split:
    """How the job runs: as its record says once its chunks were sent; else one task per part to reduce
    when two or more of its parts are not kept yet (or one, with its cases split), else the case tasks or
    the frequency-response chunks of its spec (:func:`jobs.chunks.split_of`)."""
    if rec.get("chunks"):
        return Split(chunk_kind(rec), int(rec["chunks"]["of"]))
    parts = parts_reduced_in_job(spec)
    if not parts or (len(parts) < 2 and case_tasks_of(spec) == 1):
        return split_of(spec, len(parts), 0)
    keys, error = _classified(lambda: _reduction_keys(store, rec, spec), rec["id"])
    if error is not None:            # a missing input: the one-task run reports it
        return Split(ChunkKind.FRF, 1)
    kept = Reductions(store)
    return split_of(spec, len(parts), sum(kept.kept(rec["owner"], k) is None for k in keys.values()))


def execute(store: Store, job_id: str, *, max_attempts: int, heartbeat_seconds: float,
            max_frequencies: int = 10_000, dispatch_chunk: Optional[DispatchChunk] = None,
            max_stored_bytes: int = 0, time_limits: tuple[type[BaseException], ...] = ()) -> str:
    """Run one job; return its final (or current) status.

    With a ``dispatch_chunk``, a job split into n > 1 chunks (:func:`_split`: its parts' reductions, its case
    tasks, or the chunks of a direct FRF) is not run here: n chunk messages are sent (:func:`execute_chunk`),
    and the last one to finish joins them into the result (or sends the next stage's). ``time_limits``: the
    exceptions that mean the job passed its soft time limit."""
    started = lifecycle.start(store, job_id, runner=this_runner(), host=this_host(), max_attempts=max_attempts)
    rec = started.record
    if rec is None:
        log.warning("job %s: no such job record; dropping the message", job_id)
        return "unknown"
    if started.action is StartAction.SKIP:
        log.info("job %s: %s, not running it", job_id, rec["status"])
        return rec["status"]
    spec, error = _classified(lambda: parse_spec(rec["spec"]), job_id)
    if error is None and dispatch_chunk is not None:
        split = _split(store, rec, spec)
        if split.n > 1 or stage_after(spec, split.kind) is not None:
            return _dispatch_chunks(store, rec, spec, split, dispatch_chunk,
                                    resend_started=started.action is StartAction.RUN,
                                    limits=Limits(heartbeat_seconds, max_frequencies, time_limits))
    stop = Heartbeat(store, job_id, heartbeat_seconds)
    status = JobStatus.CANCELLED.value
    try:
        if error is None:
            result, error = _classified(lambda: _run(store, rec, spec, max_frequencies, max_stored_bytes), job_id,
                                        time_limits)
        status = _finish(store, job_id, None if error else result, error)
        return status
    except JobCancelled:
        return status
    finally:
        stop.set()
        if status != JobStatus.SUCCEEDED.value:
            store.drop_shapes(job_id)
            if spec is not None and spec.type in STORING_TYPES:
                store.drop_job_matrices(rec["owner"], job_id)      # failed, cancelled or not stored


@dataclass(frozen=True)
class Limits:
    """The worker's settings a join runs under."""
    heartbeat_seconds: float = 10.0
    max_frequencies: int = 10_000
    time_limits: tuple[type[BaseException], ...] = ()


def _dispatch_chunks(store: Store, rec: dict, spec: Optional[JobSpec], split: Split, dispatch_chunk: DispatchChunk,
                     resend_started: bool = True, limits: Limits = Limits()) -> str:
    """Send the chunks not done yet and leave the job running; when every chunk is done but the join (or
    the start of the next stage) was lost with its worker, do it here, beating (see
    :func:`jobs.lifecycle.mark_chunks_sent`)."""
    job_id, n = rec["id"], split.n
    rec = lifecycle.mark_chunks_sent(store, job_id, split, resend_started)
    if rec is None or rec["status"] != JobStatus.RUNNING.value:
        return "unknown" if rec is None else rec["status"]
    if len(rec["chunks"]["done"]) == n:
        stop = Heartbeat(store, job_id, limits.heartbeat_seconds)
        try:
            return _join_or_next_stage(store, rec, spec, n, dispatch_chunk, limits)
        except JobCancelled:
            return JobStatus.CANCELLED.value
        finally:
            stop.set()
    for i in range(n):
        if i not in rec["chunks"]["started"]:
            dispatch_chunk(job_id, i, n, split.kind.value)
    return JobStatus.RUNNING.value


def _join_or_next_stage(store: Store, rec: dict, spec: JobSpec, n: int, dispatch_chunk: Optional[DispatchChunk],
                        limits: Limits) -> str:
    """Every one of the job's ``n`` chunks is done: send the chunks of its next stage
    (:func:`jobs.chunks.stage_after`; their partial results replace this stage's), or join. Without a
    ``dispatch_chunk`` (a caller with no queue) the join runs the rest of the job itself."""
    after = stage_after(spec, chunk_kind(rec)) if dispatch_chunk is not None else None
    if after is None:
        return _join(store, rec, spec, n, max_frequencies=limits.max_frequencies, time_limits=limits.time_limits)
    hold("stage-ending")
    staged = lifecycle.begin_stage(store, rec["id"], chunk_kind(rec), after)
    if staged is None:                   # another delivery moved the job on, or it ended
        status = (store.get_job(rec["id"]) or {}).get("status", "unknown")
        if status in ENDED_WITHOUT_RESULT:
            _drop_chunk_files(store, rec["id"])
        return status
    store.drop_partials(rec["id"])
    log.info("job %s: %d %s chunks done; sending %d %s chunks", rec["id"], n, chunk_kind(rec).value, after.n,
             after.kind.value)
    hold("stage-recorded")
    for i in range(after.n):
        dispatch_chunk(rec["id"], i, after.n, after.kind.value)
    return JobStatus.RUNNING.value


def _join(store: Store, rec: dict, spec: JobSpec, n: int, *, max_frequencies: int,
          time_limits: tuple[type[BaseException], ...] = ()) -> str:
    """Join the job's ``n`` done chunks into its result and record how it ended: the FRF chunks' partial
    results concatenated (:func:`jobs.runners.join_chunks`), the case tasks' cases in spec order
    (:func:`jobs.runners.join_case_chunks`), or the system assembled from the reductions the chunks kept and
    analysed (the whole analysis runs here)."""
    job_id = rec["id"]
    partials = [store.get_partial(job_id, i, chunk_kind(rec).value) for i in range(n)]
    if chunk_kind(rec) is ChunkKind.FRF:
        result, error = _classified(lambda: join_chunks(partials), job_id)
    elif chunk_kind(rec) is ChunkKind.CASES:
        result, error = _classified(lambda: join_case_chunks(partials), job_id)
    else:
        reused = {p["key"]: p["reused"] for p in partials if p is not None}
        result, error = _classified(lambda: _run(store, rec, spec, max_frequencies, reused=reused), job_id,
                                    time_limits)
    status = _finish(store, job_id, result, error)
    store.drop_partials(job_id)
    return status


def _chunk_result(store: Store, rec: dict, spec: JobSpec, chunk: int, n: int, max_frequencies: int) -> dict:
    """What chunk ``chunk`` of ``n`` computes, as its partial result: its share of the frequency grid or of
    the cases, or its part's reduction kept in the store ({"part", "key", "reused", "seconds"})."""
    resolve, job_id = store_resolver(store, rec["owner"]), rec["id"]
    kind = chunk_kind(rec)
    if kind is not ChunkKind.REDUCTIONS:          # its parts' reductions taken where kept, and kept where made
        share = {"frf_chunk": (chunk, n)} if kind is ChunkKind.FRF else {"case_chunk": (chunk, n)}
        stores_shapes = kind is ChunkKind.CASES or chunk == 0      # a case task its cases', FRF chunk 0 all
        return to_json_ready(run_job(spec, resolve, _progress(store, job_id, False), max_frequencies=max_frequencies,
                                     shapes_sink=shapes_sink(store, job_id) if stores_shapes else None,
                                     reduce=KeptReductions(Reductions(store), rec["owner"], job_id), **share))
    t0 = time.perf_counter()
    name = parts_reduced_in_job(spec)[chunk]
    key = reduction_key(spec, name, part_hashes(spec, name, input_sha256(spec, resolve)))
    got = KeptReductions(Reductions(store), rec["owner"], job_id).take_or_reduce(
        key, lambda: reduce_job_part(spec, resolve, name))
    if got.made:
        log.info("job %s: part %s reduced and kept (key %s)", job_id, name, key[:12])
        hold("reduction-kept")
    return {"partial": {"chunk": chunk, "of": n}, "part": name, "key": key, "reused": got.reused,
            "seconds": time.perf_counter() - t0}


def execute_chunk(store: Store, job_id: str, chunk: int, n: int, *, heartbeat_seconds: float,
                  max_frequencies: int = 10_000, time_limits: tuple[type[BaseException], ...] = (),
                  dispatch_chunk: Optional[DispatchChunk] = None, kind: Optional[str] = None) -> str:
    """Run chunk ``chunk`` of ``n`` of a chunked job (:func:`_chunk_result`); the last chunk to finish joins
    them (:func:`_join`) and stores the job's result, or sends the chunks of the job's next stage
    (:func:`_join_or_next_stage`). A redelivered chunk whose worker died on this host runs again at once (a
    reduction it kept before it died is taken, not made again). The chunk is one of the job's current stage:
    ``n`` is taken from the record. A message sent for a stage the job has left (``kind``, the kind of chunk
    it was sent for) runs nothing and sends the current stage's chunks that never started: it is a copy
    sent again, or the redelivery of the chunk that began the stage and died before sending them all."""
    limits = Limits(heartbeat_seconds, max_frequencies, time_limits)
    if kind is not None:
        rec = store.get_job(job_id)
        if rec is not None and rec.get("chunks") and chunk_kind(rec).value != kind:
            return _message_of_an_ended_stage(store, rec, dispatch_chunk, limits)
    claim = store.claim_chunk(job_id, chunk, this_runner(), this_host())
    rec = claim.record
    if not claim.run:
        # done, started by a runner that may still be alive (a copy sent again while the first waited),
        # not a chunk of the job's current stage, or the job is no longer running
        return "unknown" if rec is None else rec["status"]
    n, stage = int(rec["chunks"]["of"]), chunk_kind(rec)
    if claim.retaken:
        log.warning("job %s chunk %d/%d: its earlier worker died; running it again", job_id, chunk + 1, n)
    stop = Heartbeat(store, job_id, heartbeat_seconds)
    try:
        hold("chunk-claimed")
        spec = parse_spec(rec["spec"])
        part, error = _classified(lambda: _chunk_result(store, rec, spec, chunk, n, max_frequencies), job_id,
                                  time_limits)
        if error is not None:
            _drop_chunk_files(store, job_id)
            return _finish(store, job_id, None, error)
        store.put_partial(job_id, chunk, part, stage.value)
        done = store.finish_chunk(job_id, chunk, stage.value)
        if not done.last:
            if done.record is not None and done.record["status"] in ENDED_WITHOUT_RESULT:
                _drop_chunk_files(store, job_id)
            return "unknown" if done.record is None else done.record["status"]
        hold("chunks-done")
        return _join_or_next_stage(store, done.record, spec, n, dispatch_chunk, limits)
    except JobCancelled:
        _drop_chunk_files(store, job_id)
        return JobStatus.CANCELLED.value
    finally:
        stop.set()


ENDED_WITHOUT_RESULT = (JobStatus.CANCELLED.value, JobStatus.FAILED.value)


def _message_of_an_ended_stage(store: Store, rec: dict, dispatch_chunk: Optional[DispatchChunk],
                               limits: Limits) -> str:
    """The job's status, after sending its current stage's chunks that never started (see
    :func:`execute_chunk`; a running job with such chunks only, and only with a queue to send them to: a
    stage whose chunks have all started is left to them and their join)."""
    if rec["status"] != JobStatus.RUNNING.value or dispatch_chunk is None or not chunks_waiting(rec):
        return rec["status"]
    log.warning("job %s: a chunk message of an ended stage; sending the %s chunks not started", rec["id"],
                chunk_kind(rec).value)
    spec, error = _classified(lambda: parse_spec(rec["spec"]), rec["id"])
    if error is not None:
        return rec["status"]
    return _dispatch_chunks(store, rec, spec, _split(store, rec, spec), dispatch_chunk, resend_started=False,
                            limits=limits)


def _drop_chunk_files(store: Store, job_id: str) -> None:
    """A chunked job that ends without a result: its chunks' partial results and mode-shape downloads go."""
    store.drop_partials(job_id)
    store.drop_shapes(job_id)


def hold(point: str) -> None:
    """A test hook at a crash window: with ``FREEFREE_HOLD_AT`` = "<point>:<seconds>" the process logs that
    it holds at ``point`` (with its pid) and waits there, so that a test can kill it inside the window
    (after a chunk is claimed, its runner recorded and its heartbeat started, before its work:
    "chunk-claimed"; after a reduction is kept and before its chunk is marked done: "reduction-kept"; after
    every chunk is done and before the join's result is written or the next stage recorded: "chunks-done";
    there, in a job with a next stage only: "stage-ending"; after the next stage is recorded and before its
    chunk messages are sent: "stage-recorded"). Unset, it does nothing."""
    where, _, seconds = os.environ.get("FREEFREE_HOLD_AT", "").partition(":")
    if where == point:
        log.warning("holding at %s (pid %d) for %s s", point, os.getpid(), seconds)
        time.sleep(float(seconds or 30))
