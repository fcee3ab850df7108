"""``/v1/jobs``: submit (validated synchronously, 202), status, result, cancel, list."""
from __future__ import annotations

import asyncio
import json
import re
import time
from typing import Literal, Optional

from fastapi import APIRouter, BackgroundTasks, Depends, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from pydantic import BaseModel

from freefree.errors import InputError
from jobs import lifecycle, outbox, webhooks
from jobs.access import owned_job
from jobs.paging import next_cursor
from jobs.preflight import PreflightError, StoreCatalog, check_spec
from jobs.status import JobStatus as JobState, status_record
from jobs.store import ACTIVE, TERMINAL, Store, new_id
from schemas.errors import ErrorBody
from schemas.spec import JobSpec, parse_spec, spec_sha256
from service.dependencies import principal, store
from service.errors import ApiError, expired, not_found, page_cursor

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

ERRORS = {401: {"model": ErrorBody}, 404: {"model": ErrorBody}, 409: {"model": ErrorBody},
          410: {"model": ErrorBody}, 422: {"model": ErrorBody}, 429: {"model": ErrorBody}, 503: {"model": ErrorBody}}


class Progress(BaseModel):
    stage: str
    fraction: float


class JobError(BaseModel):
    code: str
    message: str


class Notification(BaseModel):
    attempt: int
    at: str
    status_code: Optional[int] = None     # the HTTP status the webhook's URL answered
    error: Optional[str] = None           # why the attempt failed (no answer, or a status not 2xx)


class JobStatus(BaseModel):
    id: str
    name: Optional[str] = None
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: Progress
    error: Optional[JobError] = None
    created_at: str
    started_at: Optional[str] = None
    finished_at: Optional[str] = None
    attempts: int = 0
    expired_at: Optional[str] = None     # set once retention deleted its results (FREEFREE_RETENTION_DAYS)
    notifications: list[Notification] = []   # the delivery attempts of its webhook (spec notify), once it ended


class JobList(BaseModel):
    jobs: list[JobStatus]
    total: int
    limit: int
    offset: int
    next_page_token: Optional[str] = None


public = status_record


def _owned(st: Store, job_id: str, who: str) -> dict:
    rec = owned_job(st, job_id, who)
    if rec is None:
        raise not_found("job", job_id)
    return rec


async def _send_new(request: Request, st: Store, job_id: str) -> None:
    """Send a recorded job's message (the outbox: it is pending in the record until sent); a broker that is
    away fails the job (503), and a retry with its Idempotency-Key queues it again."""
    try:
        await run_in_threadpool(outbox.send, st, job_id, request.app.state.send_job)
    except Exception as exc:  # noqa: BLE001 - broker down
        await run_in_threadpool(outbox.fail_unsent, st, job_id, type(exc).__name__)
        raise ApiError(503, "broker_unavailable", f"the job could not be queued: the broker is not reachable "
                       f"({type(exc).__name__}: {exc})", {"Retry-After": "5"}) from None


def _accepted(request: Request, rec: dict) -> JSONResponse:
    return JSONResponse(public(rec), status_code=202, headers={
        "Location": f"/v1/jobs/{rec['id']}", "Retry-After": str(request.app.state.settings.retry_after_seconds)})


@router.post("", status_code=202, response_model=JobStatus, responses=ERRORS,
             summary="Submit a job spec (matrices by id); validated now, run by a worker")
async def submit_job(spec: JobSpec, request: Request, who: str = Depends(principal), st: Store = Depends(store),
                     idempotency_key: Optional[str] = Header(None, max_length=200)):
    # validation and the store's file work run in the thread pool, so they never block the event loop
    rec, must_send = await run_in_threadpool(_register_job, request, spec, who, st, idempotency_key)
    if must_send:
        await _send_new(request, st, rec["id"])
    return _accepted(request, rec)


def _register_job(request: Request, spec: JobSpec, who: str, st: Store,
                  idempotency_key: Optional[str]) -> tuple[dict, bool]:
    """Validate the spec against the caller's uploads and record its job (with the Idempotency-Key bound
    to it in the same transaction); (record, its message must be sent by this request)."""
    settings = request.app.state.settings
    try:
        check_spec(spec, StoreCatalog(st, who), settings.max_frequencies)
        webhooks.check_notify(spec.notify, settings, who)
    except (PreflightError, webhooks.WebhookRefused) as exc:
        raise ApiError(422, exc.code, str(exc)) from None
    except InputError as exc:
        raise ApiError(422, "invalid_input", str(exc)) from None
    body = spec.model_dump(mode="json")
    spec_hash = spec_sha256(spec)
    if idempotency_key:
        earlier = _earlier_submission(st, who, idempotency_key, spec_hash)
        if earlier is not None:
            return earlier
    if settings.max_concurrent_jobs and st.active_jobs(who) >= settings.max_concurrent_jobs:
        raise ApiError(429, "too_many_jobs", f"{who!r} has {settings.max_concurrent_jobs} queued or running "
                       "jobs, the limit; wait for one to finish", {"Retry-After": "10"})
    rec, created = st.create_job_once(who, body, new_id("job"),
                                      idempotency=(idempotency_key, spec_hash) if idempotency_key else None)
    if created:
        return rec, True
    earlier = _earlier_submission(st, who, idempotency_key, spec_hash)    # a concurrent request took the key
    if earlier is None:
        raise ApiError(503, "store_conflict", "the job could not be recorded; try again", {"Retry-After": "1"})
    return earlier


def _earlier_submission(st: Store, who: str, key: str, spec_hash: str) -> Optional[tuple[dict, bool]]:
    """The job an Idempotency-Key is bound to, brought back to queued if only the broker failed it (see
    :func:`jobs.outbox.revive_for_retry`); None if the key is unused."""
    earlier = st.idempotent_job(who, key)
    if earlier is None:
        return None
    if earlier["spec_sha256"] != spec_hash and not _same_spec_today(st, earlier["job_id"], spec_hash):
        raise ApiError(409, "idempotency_conflict", "this Idempotency-Key was used with a different job spec")
    rec, must_send = outbox.revive_for_retry(st, earlier["job_id"])
    if rec is None:
        raise ApiError(409, "idempotency_conflict", "the job of this Idempotency-Key no longer exists")
    return rec, must_send


def _same_spec_today(st: Store, job_id: str, spec_hash: str) -> bool:
    """Whether the job's stored spec, read by today's schema (the defaults of fields added since then
    filled in), is the spec of ``spec_hash``: a key bound before such a field was added still returns its
    job to a client that sends the same spec again."""
    rec = st.get_job(job_id)
    if rec is None:
        return False
    try:
        return spec_sha256(parse_spec(rec["spec"])) == spec_hash
    except ValueError:                     # pydantic's ValidationError: a spec today's schema refuses
        return False


async def _reap(request: Request, st: Store, rec: dict) -> dict:
    """A running job whose heartbeat stopped has lost its worker: queue it again, or fail it past the
    attempt limit (the background sweeper does the same for jobs nobody polls)."""
    settings = request.app.state.settings
    if not lifecycle.is_stale(rec, settings.stale_after_seconds):
        return rec
    await run_in_threadpool(lifecycle.reap, st, rec["id"], stale_after=settings.stale_after_seconds,
                            max_attempts=settings.max_attempts, enqueue=request.app.state.send_job)
    return st.get_job(rec["id"]) or rec


MAX_WAIT = 30.0
_POLL = 0.1


def _observed(rec: dict) -> tuple:
    return rec["status"], rec.get("progress"), rec.get("error")


async def _next_change(request: Request, st: Store, rec: dict, wait: float) -> dict:
    """The job record once its status, progress or error differ from ``rec``'s, or after ``wait`` s."""
    if wait <= 0 or rec["status"] in TERMINAL:
        return rec
    seen, version = _observed(rec), st.job_version(rec["id"])
    deadline = time.monotonic() + min(wait, MAX_WAIT)
    next_check = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        await asyncio.sleep(min(_POLL, max(0.0, deadline - time.monotonic())))
        v = st.job_version(rec["id"])
        if v != version:
            version = v
            new = st.get_job(rec["id"])
            if new is None or _observed(new) != seen:
                return new or rec
        if time.monotonic() > next_check:
            next_check = time.monotonic() + 1.0
            if await request.is_disconnected():
                break
    return st.get_job(rec["id"]) or rec


@router.get("", response_model=JobList, responses=ERRORS, summary="The caller's jobs, newest first")
def list_jobs(who: str = Depends(principal), st: Store = Depends(store),
              limit: int = Query(50, ge=1, le=1000), offset: int = Query(0, ge=0, le=10 ** 9),
              status: Optional[Literal["queued", "running", "succeeded", "failed", "cancelled"]] = None,
              page_token: Optional[str] = Query(None, max_length=200, description="the next_page_token of the "
                                                "page before (an indexed read however deep; use instead of offset)")):
    after = page_cursor(page_token)
    recs, total = st.list_jobs(who, limit + 1, offset, status, after)
    return {"jobs": [public(r) for r in recs[:limit]], "total": total, "limit": limit, "offset": offset,
            "next_page_token": next_cursor(recs, limit, len(recs) > limit)}


@router.get("/{job_id}", response_model=JobStatus, responses=ERRORS,
            summary="A job's status; with ?wait=S a long-poll that answers once status or progress change")
async def get_job(job_id: str, request: Request, who: str = Depends(principal), st: Store = Depends(store),
                  wait: float = Query(0.0, ge=0, le=MAX_WAIT, description="long-poll: answer as soon as the "
                                      "status, progress or error change, or after this many seconds (max 30)")):
    rec = await _reap(request, st, _owned(st, job_id, who))
    rec = await _next_change(request, st, rec, wait)
    headers = {"Retry-After": str(request.app.state.settings.retry_after_seconds)} \
        if rec["status"] in ACTIVE else None
    return JSONResponse(public(rec), headers=headers)


KEEPALIVE = 15.0


@router.get("/{job_id}/events", responses={**ERRORS, 200: {"content": {"text/event-stream": {}}, "description":
            "server-sent events: one 'status' event (data: the JobStatus JSON) now and at each change of "
            "status, progress or error; the stream ends after the terminal status"}},
            summary="Progress as server-sent events (for the portal)")
async def job_events(job_id: str, request: Request, who: str = Depends(principal), st: Store = Depends(store)):
    rec = await _reap(request, st, _owned(st, job_id, who))

    async def stream():
        current, n = rec, 0
        while True:
            n += 1
            yield f"id: {n}\nevent: status\ndata: {json.dumps(public(current))}\n\n"
            if current["status"] in TERMINAL:
                return
            while True:
                new = await _next_change(request, st, current, KEEPALIVE)
                if await request.is_disconnected():
                    return
                new = await _reap(request, st, new)
                if _observed(new) != _observed(current):
                    current = new
                    break
                yield ": keep-alive\n\n"

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


def _result_path(request: Request, st: Store, job_id: str, who: str):
    """The stored result file of a finished job; 409 while it runs or when it did not succeed."""
    rec = _owned(st, job_id, who)
    if rec.get("expired_at"):
        raise expired(job_id, rec["expired_at"], request.app.state.settings.retention_days)
    if rec["status"] == "succeeded":
        path = st.result_path(job_id)
        if path is None:
            raise ApiError(500, "result_missing", f"job {job_id} succeeded but its result file is missing")
        return path
    if rec["status"] in ACTIVE:
        raise ApiError(409, "not_finished", f"job {job_id} is {rec['status']}; poll GET /v1/jobs/{job_id}",
                       {"Retry-After": str(request.app.state.settings.retry_after_seconds)})
    err = rec.get("error") or {}
    raise ApiError(409, f"job_{rec['status']}", f"job {job_id} {rec['status']}: "
                   f"{err.get('message', 'no result')}")


@router.get("/{job_id}/result", responses={**ERRORS, 200: {"content": {"application/json": {}},
                                                            "description": "the result JSON (JobResult)"}})
def get_result(job_id: str, request: Request, who: str = Depends(principal), st: Store = Depends(store)):
    return FileResponse(_result_path(request, st, job_id, who), media_type="application/json")


def _frf_cases(request: Request, st: Store, job_id: str, who: str, output: str) -> list[tuple[dict, dict]]:
    """(case, curve) of every case whose frequency response has the output ``output``."""
    result = json.loads(_result_path(request, st, job_id, who).read_text())
    found, names = [], set()
    for case in result.get("cases", []):
        block = case.get("frf")
        if not block:
            continue
        for curve in block["outputs"]:
            names.add(curve["name"])
            if curve["name"] == output:
                found.append((case, curve))
    if not names:
        raise ApiError(404, "not_found", f"job {job_id} computed no frequency response (no frf in its spec)")
    if not found:
        raise ApiError(404, "not_found", f"job {job_id} has no FRF output {output!r}; outputs: {sorted(names)}")
    return found


@router.get("/{job_id}/frf/{output}.csv", responses={**ERRORS, 200: {"content": {"text/csv": {}}}},
            summary="one FRF curve as CSV (frequency, real, imag, magnitude, phase)")
def frf_csv(job_id: str, output: str, request: Request,
            case: Optional[str] = Query(None, max_length=200, description="the case (may be left out when only "
                                        "one case has the output)"),
            who: str = Depends(principal), st: Store = Depends(store)):
    from freefree.frf import curves_csv
    found = _frf_cases(request, st, job_id, who, output)
    if case is None and len(found) > 1:
        raise ApiError(422, "case_required", f"job {job_id} has output {output!r} in {len(found)} cases; name one "
                       f"with ?case= (cases: {[f[0]['name'] for f in found]})")
    pick = found[0] if case is None else next((f for f in found if f[0]["name"] == case), None)
    if pick is None:
        raise ApiError(404, "not_found", f"job {job_id}: no case {case!r} with output {output!r}; cases: "
                       f"{[f[0]['name'] for f in found]}")
    text = curves_csv(pick[0]["frf"]["frequency_hz"], [pick[1]])
    safe = re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{job_id}_{pick[0]['name']}_{output}")[:150]
    return Response(text, media_type="text/csv", headers={"Content-Disposition": f'attachment; filename="{safe}.csv"'})


@router.get("/{job_id}/frf/{output}.svg", responses={**ERRORS, 200: {"content": {"image/svg+xml": {}}}},
            summary="the curves of every case for one FRF output, as an SVG plot")
def frf_svg(job_id: str, output: str, request: Request, who: str = Depends(principal), st: Store = Depends(store)):
    from freefree.frf import plot_svg
    found = _frf_cases(request, st, job_id, who, output)
    series = [(c["name"], c["frf"]["frequency_hz"], curve["magnitude"]) for c, curve in found]
    curve = found[0][1]
    return Response(plot_svg(output, series, unit=curve.get("unit", ""), quantity=curve.get("quantity", "")),
                    media_type="image/svg+xml")


@router.get("/{job_id}/shapes", responses={**ERRORS, 200: {"content": {"application/octet-stream": {}}, "description":
            "the case's mode shapes at every grid (freefree.shapes): 'FFSHAPE1', a little-endian uint32 header "
            "length, the JSON header (case, modes, grids, xyz, components, free_surface, shape), padding to 8 "
            "bytes, then float32 values[mode, grid, component] in C order"}},
            summary="A case's mode shapes (eigen.shapes in the spec) as one compact binary download")
def get_shapes(job_id: str, request: Request, case: Optional[str] = Query(None, max_length=200, description=
               "the case's name (may be left out when the job has one case)"),
               who: str = Depends(principal), st: Store = Depends(store)):
    cases = [c.get("name") for c in json.loads(_result_path(request, st, job_id, who).read_text()).get("cases", [])]
    if case is None and len(cases) != 1:
        raise ApiError(422, "case_required", f"job {job_id} has {len(cases)} cases; name one with ?case= "
                       f"(cases: {cases})")
    name = cases[0] if case is None else case
    if name not in cases:
        raise ApiError(404, "not_found", f"job {job_id} has no case {name!r}; cases: {cases}")
    path = st.shapes_path(job_id, cases.index(name))
    if path is None:
        raise ApiError(404, "not_found", f"job {job_id} computed no mode shapes (ask for them with eigen.shapes "
                       "in the spec)")
    safe = re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{job_id}_{name}")[:150]
    return FileResponse(path, media_type="application/octet-stream", filename=f"{safe}.shapes.bin")


@router.post("/{job_id}/cancel", response_model=JobStatus, responses=ERRORS)
def cancel_job(job_id: str, request: Request, background: BackgroundTasks, who: str = Depends(principal),
               st: Store = Depends(store)):
    _owned(st, job_id, who)
    changed = lifecycle.cancel(st, job_id)
    rec = changed.record
    if rec is None:                             # its record went (retention) between the two reads
        raise not_found("job", job_id)
    if rec.get("notify_state") == "pending":     # its webhook, after the answer (the sweeper if this dies)
        background.add_task(webhooks.deliver_quietly, st, request.app.state.settings, job_id)
    if changed.applied:                          # the processes computing it end now, after the answer
        background.add_task(request.app.state.stop_job, st, rec)
    if rec["status"] in (JobState.SUCCEEDED.value, JobState.FAILED.value):
        raise ApiError(409, "already_finished", f"job {job_id} has {rec['status']} already")
    return public(rec)
