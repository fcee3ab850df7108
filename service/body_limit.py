"""A size limit on request bodies, enforced while they are read (ASGI middleware).

A body whose ``Content-Length`` is over the limit is answered 413 before a byte of it is read; a body
without one (chunked) is counted as it arrives and refused as soon as it passes the limit, so a 100 MB
job spec never sits in the API's memory. The routes that stream their own bodies to disk (uploads,
with their own limit) are exempt.
"""
from __future__ import annotations

import json

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

SETTING = "FREEFREE_MAX_SPEC_BYTES"


class BodyTooLarge(HTTPException):
    """Raised from ``receive``: an HTTPException, so FastAPI's body reading passes it on as it is."""

    def __init__(self, limit: int):
        super().__init__(413, f"the request body is larger than the limit of {limit:,} bytes ({SETTING}); "
                              "send matrices as uploads (POST /v1/matrices) and reference them by id")


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int, exempt: frozenset[tuple[str, str]] = frozenset()):
        self.app, self.max_bytes, self.exempt = app, max_bytes, exempt

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (scope["method"], scope["path"]) in self.exempt:
            await self.app(scope, receive, send)
            return
        if _content_length(scope) > self.max_bytes:
            await _refuse(send, BodyTooLarge(self.max_bytes))
            return
        received, started = 0, False

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise BodyTooLarge(self.max_bytes)
            return message

        async def watched(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, watched)
        except BodyTooLarge as exc:          # raised outside the app's own error handling
            if started:
                raise
            await _refuse(send, exc)


def _content_length(scope: Scope) -> int:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            return int(value) if value.isdigit() else 0
    return 0


async def _refuse(send: Send, exc: BodyTooLarge) -> None:
    body = json.dumps({"code": "too_large", "message": exc.detail}).encode()
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})
