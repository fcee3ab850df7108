"""``/v1/matrices``: upload (streamed), describe, delete."""
from __future__ import annotations

from typing import Optional

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel

from freefree.errors import InputError
from jobs.access import QuotaExceeded, check_room, owned_matrix
from jobs.inspect import choose_format
from jobs.paging import next_cursor
from jobs.store import Store
from schemas.errors import ErrorBody
from service import matrices as mx
from service import uploads
from service.dependencies import principal, store
from service.errors import ApiError, not_found, page_cursor

router = APIRouter(prefix="/v1/matrices", tags=["matrices"])

PUBLIC = ("id", "name", "format", "kind", "shape", "nnz", "dtype", "symmetric", "asymmetry", "sparse", "sha256",
          "bytes", "op4_name", "n_dof", "n_elements", "created_at")


class MatrixInfo(BaseModel):
    id: str
    name: str
    format: str
    kind: str
    shape: list[int]
    nnz: Optional[int] = None
    dtype: Optional[str] = None
    symmetric: Optional[bool] = None
    asymmetry: Optional[float] = None
    sparse: Optional[bool] = None
    sha256: str
    bytes: int
    op4_name: Optional[str] = None
    n_dof: Optional[int] = None
    n_elements: Optional[int] = None
    created_at: str


class MatrixList(BaseModel):
    matrices: list[MatrixInfo]


class MatrixPage(BaseModel):
    matrices: list[MatrixInfo]
    total: int
    limit: int
    next_page_token: Optional[str] = None


def public(meta: dict) -> dict:
    return {k: meta.get(k) for k in PUBLIC if k in meta}


ERRORS = {401: {"model": ErrorBody}, 404: {"model": ErrorBody}}
UPLOAD_ERRORS = {401: {"model": ErrorBody}, 403: {"model": ErrorBody, "description": "stored-bytes quota"},
                 413: {"model": ErrorBody}, 415: {"model": ErrorBody}, 422: {"model": ErrorBody}}

UPLOAD_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["file"],
    "properties": {"file": {"type": "string", "format": "binary"},
                   "format": {"type": "string", "enum": ["mtx", "npy", "npz", "csv", "op4"],
                              "description": "default: from the file name"}}}}}}}


def _room(st: Store, who: str, size: int, max_stored_bytes: int) -> None:
    """403 when an upload (of ``size`` bytes; 0: before it is received) would exceed the owner's quota."""
    try:
        check_room(st, who, size, max_stored_bytes, f"this upload ({size} bytes)" if size else "an upload")
    except QuotaExceeded as exc:
        raise ApiError(403, "quota_exceeded", str(exc)) from None


def _owned(st: Store, matrix_id: str, who: str) -> dict:
    meta = owned_matrix(st, matrix_id, who)
    if meta is None:
        raise not_found("matrix", matrix_id)
    return meta


@router.post("", status_code=201, response_model=MatrixList, responses=UPLOAD_ERRORS, openapi_extra=UPLOAD_BODY,
             summary="Upload a matrix file (Matrix Market, .npy, .npz, OP4) or a CSV DOF table")
async def upload_matrix(request: Request, who: str = Depends(principal), st: Store = Depends(store)):
    settings = request.app.state.settings
    _room(st, who, 0, settings.max_stored_bytes)
    part = st.new_upload_path()
    created: list[dict] = []
    try:
        up = await uploads.receive(request, part, settings.max_upload_bytes)
        fmt = choose_format(up.fields.get("format") or None, up.filename)
        entries = await mx.analyse(part, fmt, up.filename, max_entries=settings.max_entries,
                                   max_bytes=settings.max_matrix_bytes,
                                   timeout=settings.inspect_timeout_seconds, mode=settings.inspect_mode,
                                   limiter=getattr(request.app.state, "inspect_limiter", None))
        _room(st, who, up.size, settings.max_stored_bytes)
        try:
            for e in entries:
                source = e.pop("source")
                created.append(st.add_matrix(who, {**e, "sha256": up.sha256, "upload_name": up.filename},
                                             source, move=True))
        except BaseException:
            for m in created:               # an OP4 file's matrices are stored all or none
                st.delete_matrix(m["id"])
            raise
    except InputError as exc:
        raise ApiError(422, "invalid_input", str(exc)) from None
    finally:
        uploads.remove(part)
        for leftover in part.parent.glob(part.name + ".*"):
            uploads.remove(leftover)
    return {"matrices": [public(m) for m in created]}


@router.get("", response_model=MatrixPage, responses=ERRORS, summary="The caller's matrices, newest first")
def list_matrices(who: str = Depends(principal), st: Store = Depends(store), limit: int = Query(50, ge=1, le=1000),
                  page_token: Optional[str] = Query(None, max_length=200,
                                                    description="the next_page_token of the page before")):
    metas, total = st.list_matrices(who, limit + 1, page_cursor(page_token))
    return {"matrices": [public(m) for m in metas[:limit]], "total": total, "limit": limit,
            "next_page_token": next_cursor(metas, limit, len(metas) > limit)}


@router.get("/{matrix_id}", response_model=MatrixInfo, responses=ERRORS)
def get_matrix(matrix_id: str, who: str = Depends(principal), st: Store = Depends(store)):
    return public(_owned(st, matrix_id, who))


@router.delete("/{matrix_id}", status_code=204, responses=ERRORS)
def delete_matrix(matrix_id: str, who: str = Depends(principal), st: Store = Depends(store)):
    _owned(st, matrix_id, who)
    st.delete_matrix(matrix_id)
    return Response(status_code=204)
