"""JSON errors ``{"code", "message"}`` for every failure; bad input is never a 500."""
from __future__ import annotations

import logging
from typing import Optional

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from freefree.errors import InputError, shown
from schemas.spec_errors import spec_error_location, spec_errors_message

log = logging.getLogger("freefree.service")


class ApiError(Exception):
    def __init__(self, status: int, code: str, message: str, headers: Optional[dict] = None):
        super().__init__(message)
        self.status, self.code, self.message, self.headers = status, code, message, headers


def not_found(what: str, id_: str) -> ApiError:
    return ApiError(404, "not_found", f"no {what} with id {shown(id_)}")


def expired(job_id: str, expired_at: str, days: Optional[float]) -> ApiError:
    """410 for the result of a job whose results the retention sweep deleted."""
    period = f"{days:g} days" if days else "a period"
    return ApiError(410, "expired", f"the results of job {job_id} expired at {expired_at} and were deleted: "
                    f"a finished job keeps them for {period} (FREEFREE_RETENTION_DAYS)")


def page_cursor(token: Optional[str]):
    """The cursor a ``page_token`` query parameter names (None without one); a token this service did not
    give out is a 422."""
    from jobs.paging import BadPageToken, Cursor
    if token is None:
        return None
    try:
        return Cursor.parse(token)
    except BadPageToken as exc:
        raise ApiError(422, "invalid_input", str(exc)) from None


def _body(code: str, message: str, **extra) -> dict:
    return {"code": code, "message": message, **extra}


_HTTP_CODES = {400: "bad_request", 401: "unauthorized", 403: "forbidden", 404: "not_found",
               405: "method_not_allowed", 406: "not_acceptable", 409: "conflict", 413: "too_large",
               415: "unsupported_media_type", 422: "invalid_input", 429: "too_many_requests"}


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")


def allowed_methods(request: Request) -> str:
    """The methods some route answers on the request's path (a path may have one route per method)."""
    def routed(method: str) -> bool:
        scope = {**request.scope, "method": method}
        return any(route.matches(scope)[0] == Match.FULL for route in request.app.router.routes)
    return ", ".join(m for m in _METHODS if routed(m))


def _where(err: dict) -> list[str]:
    """An error's location: 'body' dropped, and in a job spec the job-type tag the union puts first."""
    loc = [str(p) for p in err.get("loc", ())]
    return ["body", *spec_error_location(tuple(loc[1:]))] if loc[:1] == ["body"] else loc


JSON_TYPES = ("application/json", "application/merge-patch+json")


def _validation_message(request: Request, errors: list[dict]) -> str:
    """What a 422 says: the spec's errors (unknown fields first, with the closest valid name), or, for a body
    sent without a JSON content type, the header to send."""
    if not errors:
        return "invalid request"
    body = [e for e in errors if tuple(e.get("loc", ()))[:1] == ("body",)]
    sent = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if body and request.method in ("POST", "PUT", "PATCH") and sent not in JSON_TYPES \
            and any(e.get("type") in ("model_attributes_type", "dict_type", "missing", "union_tag_invalid",
                                      "invalid_job_type", "json_invalid") for e in body):
        return (f"the body was sent as {sent or 'no content type'!r}, not JSON: send the job spec with the "
                "header 'Content-Type: application/json'")
    if len(body) == len(errors):
        return spec_errors_message([{**e, "loc": tuple(e["loc"])[1:]} for e in body])
    first = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{_loc(first)}: {first.get('msg')}{more}"


def _loc(err: dict) -> str:
    return ".".join(p for p in _where(err) if p != "body") or "request"


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api(request: Request, exc: ApiError):
        return JSONResponse(_body(exc.code, exc.message), status_code=exc.status, headers=exc.headers)

    @app.exception_handler(InputError)
    async def _input(request: Request, exc: InputError):
        return JSONResponse(_body("invalid_input", str(exc)), status_code=422)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        details = [{"loc": _where(e), "msg": str(e.get("msg", ""))} for e in errors]
        return JSONResponse(_body("invalid_request", _validation_message(request, errors), details=details),
                            status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = _HTTP_CODES.get(exc.status_code, f"http_{exc.status_code}")
        msg = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 405:
            headers["Allow"] = allowed_methods(request)
            msg = f"{request.method} is not allowed on {request.url.path}; allowed: {headers['Allow']}"
        return JSONResponse(_body(code, msg), status_code=exc.status_code, headers=headers or None)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse(_body("internal_error", f"{type(exc).__name__}: the server failed; see its log"),
                            status_code=500)
