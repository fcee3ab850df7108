"""Request dependencies: the caller's principal (API key auth), the store, the Celery publisher."""
from __future__ import annotations

import hmac

from fastapi import Request

from service.errors import ApiError
from jobs.settings import hash_key
from jobs.store import Store

LOCAL_PRINCIPAL = "local"


def principal(request: Request) -> str:
    """``Authorization: Bearer <key>`` -> principal; with no key configured everyone is 'local'."""
    table: dict[str, str] = request.app.state.key_table
    if not table:
        return LOCAL_PRINCIPAL
    header = request.headers.get("authorization", "")
    scheme, _, key = header.partition(" ")
    if scheme.lower() != "bearer" or not key.strip():
        raise ApiError(401, "unauthorized", "missing API key: send 'Authorization: Bearer <key>'",
                       {"WWW-Authenticate": "Bearer"})
    h = hash_key(key.strip())
    for known, who in table.items():
        if hmac.compare_digest(known, h):
            return who
    raise ApiError(401, "unauthorized", "unknown API key", {"WWW-Authenticate": "Bearer"})


def store(request: Request) -> Store:
    return request.app.state.store
