"""Reading an upload: metadata per matrix (and OP4 extraction), in a short-lived inspector process.

The API process never loads a matrix: ``python -m jobs.inspect`` (freefree's own readers) parses the
stored upload with a timeout and answers JSON, so a 4 GB upload costs the server its stream buffers
only. Bad input comes back as :class:`InputError` (422); a timeout or a killed inspector as an ApiError.
"""
from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Optional

from service.errors import ApiError
from jobs.inspect import InspectFailed, run_inspect


async def analyse(path: Path, fmt: str, filename: Optional[str], *, max_entries: int, timeout: float,
                  mode: str = "fork", limiter: Optional[asyncio.Semaphore] = None,
                  max_bytes: Optional[int] = None) -> list[dict]:
    """One entry per matrix: metadata plus ``source`` (the file to store, beside ``path``)."""
    label = filename or path.name
    try:
        if limiter is None:
            entries = await run_inspect(path, fmt, label, max_entries=max_entries, timeout=timeout,
                                        mode=mode, max_bytes=max_bytes)
        else:
            async with limiter:
                entries = await run_inspect(path, fmt, label, max_entries=max_entries, timeout=timeout,
                                        mode=mode, max_bytes=max_bytes)
    except InspectFailed as exc:
        raise ApiError(exc.status, exc.code, exc.message) from None
    folder = path.parent.resolve()
    for e in entries:
        src = Path(e["source"]).resolve()
        if src.parent != folder or not src.name.startswith(path.name):
            raise ApiError(500, "inspect_failed", f"the matrix inspector answered an unexpected file {src.name}")
        e["source"] = src
    return entries
