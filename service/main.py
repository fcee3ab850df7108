"""The FastAPI application: ``create_app()``; ``uvicorn service.main:create_app --factory``."""
from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Optional

import freefree
from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from jobs.settings import Settings, get_settings
from schemas.errors import ErrorBody
from jobs.sweep import sweep
from service import errors, portal, routes_jobs, routes_matrices
from service.body_limit import BodyLimit
from worker.celery_app import job_sender, job_stopper, make_celery

log = logging.getLogger("freefree.service")


def _broker_ok(app: FastAPI) -> None:
    settings: Settings = app.state.settings
    if settings.embedded:
        folder = settings.data_path / "broker" / "queue"
        if not folder.is_dir():
            raise OSError(f"broker folder {folder} missing")
        return
    with app.state.celery.connection_for_write() as conn:
        conn.ensure_connection(max_retries=1, interval_start=0, timeout=2)


async def _sweeper(app: FastAPI) -> None:
    """Every ``sweep_interval`` seconds: requeue (or fail, past max_attempts) the running jobs whose
    heartbeat is older than ``stale_after_seconds``: a job whose worker vanished is noticed without
    anyone polling it; send again the chunks that have waited past ``chunk_wait_seconds`` and the
    messages the outbox owes; remove partial uploads left by a dead API process; with
    FREEFREE_RETENTION_DAYS, expire old results and delete old records and matrices (jobs.retention)."""
    settings: Settings = app.state.settings
    while True:
        await asyncio.sleep(settings.sweep_interval)
        try:
            done = await asyncio.to_thread(sweep, app.state.store, settings, app.state.send_job)
            if done:
                log.warning("stale-job sweep: %s", ", ".join(f"{k} {v}" for k, v in done.items()))
        except Exception:  # noqa: BLE001 - the sweeper must outlive a bad sweep
            log.exception("stale-job sweep failed")


@contextlib.asynccontextmanager
async def lifespan(app: FastAPI):
    app.state.inspect_limiter = asyncio.Semaphore(app.state.settings.max_concurrent_inspections)
    task = asyncio.create_task(_sweeper(app), name="freefree-stale-sweeper")
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


_ERROR = {"content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}}
_BODY_ANSWERS = {
    "400": "the body cannot be parsed (malformed JSON or multipart framing)",
    "413": "the body is over its limit (FREEFREE_MAX_SPEC_BYTES for JSON, FREEFREE_MAX_UPLOAD_BYTES for "
           "uploads) or declares a matrix over FREEFREE_MAX_MATRIX_BYTES",
    "422": "the body is well formed but not valid: a field out of range, the spec's cross-field rules (e.g. "
           "exactly one of model or substructures), or a reference to an upload that does not exist",
}
_MULTIPART_ANSWERS = {"415": "the body is not multipart/form-data"}


def _openapi(app: FastAPI) -> dict:
    """The generated document, with the answers the body handling gives (every operation that takes a body:
    400, 413, 422; multipart ones also 415) declared beside the routes' own."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi
        doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        for ops in doc.get("paths", {}).values():
            for op in ops.values():
                content = op.get("requestBody", {}).get("content", {})
                if not content:
                    continue
                answers = dict(_BODY_ANSWERS, **(_MULTIPART_ANSWERS if "multipart/form-data" in content else {}))
                for status, why in answers.items():
                    op["responses"].setdefault(status, {"description": why, **_ERROR})
        app.openapi_schema = doc
    return app.openapi_schema


def create_app(settings: Optional[Settings] = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(title="freefree", version=freefree.__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Modal analysis of free-free launcher structural models: upload matrices, "
                              "submit job specs, fetch results. Errors are JSON {code, message}.")
    app.state.key_table = settings.key_table()           # sha256(key) -> principal
    settings = settings.model_copy(update={"api_keys": None})   # keep only the hashes in memory
    app.state.settings = settings
    app.state.store = settings.store()            # the database is migrated to the newest schema here
    app.state.store.remove_partial_uploads(settings.partial_upload_seconds)
    app.state.celery = make_celery(settings)
    app.state.send_job = job_sender(app.state.celery)       # the one place a job's message is sent from
    app.state.stop_job = job_stopper(app.state.celery)      # and the one place a cancelled job's tasks end
    errors.install(app)
    app.include_router(routes_matrices.router)
    app.include_router(routes_jobs.router)
    portal.install(app)                           # the portal at /, Swagger UI and ReDoc from local files
    app.add_middleware(BodyLimit, max_bytes=settings.max_spec_bytes,
                       exempt=frozenset({("POST", routes_matrices.router.prefix)}))   # streamed, own limit
    app.openapi = lambda: _openapi(app)

    @app.get("/healthz", tags=["health"], summary="the process is up")
    def healthz():
        return {"status": "ok"}

    @app.get("/readyz", tags=["health"], summary="the broker and the store are reachable",
             responses={503: {"model": ErrorBody, "description": "a dependency is down (which one: checks)"}})
    async def readyz(request: Request):
        # which dependency is down, never where it lives: the readiness probe needs no key; details go to the log
        checks, ok = {}, True
        for name, fn in (("store", request.app.state.store.check), ("broker", lambda: _broker_ok(request.app))):
            try:
                await run_in_threadpool(fn)
                checks[name] = "ok"
            except Exception as exc:  # noqa: BLE001
                ok = False
                checks[name] = "unavailable"
                log.warning("readiness: the %s is unavailable (%s: %s)", name, type(exc).__name__, exc)
        body = {"status": "ready" if ok else "not ready", "checks": checks,
                "broker": "embedded filesystem" if settings.embedded else "external"}
        if not ok:
            body.update(code="not_ready", message="; ".join(f"{k} unavailable" for k, v in checks.items()
                                                            if v != "ok") + " (see the server log)")
        return JSONResponse(body, status_code=200 if ok else 503)

    return app
