"""``/v1/matrices``: upload (streamed), describe, delete."""
from __future__ import annotations

from typing import Optional

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel

from freefree.errors import InputError
from schemas.errors import ErrorBody
from service import matrices as mx
from service import uploads
from service.dependencies import principal, store
from jobs.paging import next_cursor
from service.errors import ApiError, not_found, page_cursor
from worker.inspect import choose_format
from jobs.store import Store

router = APIRouter(prefix="/v1/matrices", tags=["matrices"])

PUBLIC = ("id", "name", "format", "kind", "shape", "nnz", "dtype", "symmetric", "sparse", "sha256", "bytes",
          "op4_name", "n_dof", "created_at")


class MatrixInfo(BaseModel):
    id: str
    name: str
    format: str
    kind: str
    shape: list[int]
    nnz: Optional[int] = None
    dtype: Optional[str] = None
    symmetric: Optional[bool] = None
    sparse: Optional[bool] = None
    sha256: str
    bytes: int
    op4_name: Optional[str] = None
    n_dof: Optional[int] = None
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


@router.post("", status_code=201, response_model=MatrixList, responses=UPLOAD_ERRORS, openapi_extra=UPLOAD_BODY,
             summary="Upload a matrix file (Matrix Market, .npy, .npz, OP4) or a CSV DOF table")
async def upload_matrix(request: Request, who: str = Depends(principal), st: Store = Depends(store)):
    settings = request.app.state.settings
    if settings.max_stored_bytes and st.stored_bytes(who) >= settings.max_stored_bytes:
        raise ApiError(403, "quota_exceeded", f"the stored matrices of {who!r} reach the limit of "
                       f"{settings.max_stored_bytes} bytes; delete some first")
    part = st.new_upload_path()
    created: list[dict] = []
    try:
        up = await uploads.receive(request, part, settings.max_upload_bytes)
        fmt = choose_format(up.fields.get("format") or None, up.filename)
        entries = await mx.analyse(part, fmt, up.filename, max_entries=settings.max_entries,
                                   max_bytes=settings.max_matrix_bytes,
                                   timeout=settings.inspect_timeout_seconds, mode=settings.inspect_mode,
                                   limiter=getattr(request.app.state, "inspect_limiter", None))
        if settings.max_stored_bytes and st.stored_bytes(who) + up.size > settings.max_stored_bytes:
            raise ApiError(403, "quota_exceeded", f"this upload would take {who!r} past the stored-bytes limit "
                           f"of {settings.max_stored_bytes}")
        for e in entries:
            source = e.pop("source")
            created.append(st.add_matrix(who, {**e, "sha256": up.sha256, "upload_name": up.filename},
                                         source, move=True))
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
    meta = st.get_matrix(matrix_id)
    if meta is None or meta.get("owner") != who:
        raise not_found("matrix", matrix_id)
    return public(meta)


@router.delete("/{matrix_id}", status_code=204, responses=ERRORS)
def delete_matrix(matrix_id: str, who: str = Depends(principal), st: Store = Depends(store)):
    meta = st.get_matrix(matrix_id)
    if meta is None or meta.get("owner") != who:
        raise not_found("matrix", matrix_id)
    st.delete_matrix(matrix_id)
    return Response(status_code=204)
