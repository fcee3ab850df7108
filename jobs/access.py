"""Who may touch what: a job or matrix belongs to the principal that created it, and an owner's stored
matrices stay within ``FREEFREE_MAX_STORED_BYTES``. The one place for both rules (the API, the runners)."""
from __future__ import annotations

from typing import Optional

from freefree.errors import InputError
from jobs.store import Store


class QuotaExceeded(InputError):
    """Storing more would take the owner past the stored-bytes limit (the API answers 403; a job that
    would store more fails as invalid input)."""


def owned_job(store: Store, job_id: str, owner: str) -> Optional[dict]:
    """The job record if it exists and belongs to ``owner``; None otherwise (the two are not told apart)."""
    rec = store.get_job(job_id)
    return rec if rec is not None and rec.get("owner") == owner else None


def owned_matrix(store: Store, matrix_id: Optional[str], owner: str) -> Optional[dict]:
    """The matrix metadata if it exists and belongs to ``owner``; None otherwise."""
    meta = store.get_matrix(matrix_id) if matrix_id else None
    return meta if meta is not None and meta.get("owner") == owner else None


def check_room(store: Store, owner: str, adding: int, max_stored_bytes: int, what: str) -> None:
    """Raise :class:`QuotaExceeded` if ``adding`` more bytes (0: any upload at all) would take the owner's
    stored matrices past ``max_stored_bytes`` (0: no limit)."""
    if not max_stored_bytes:
        return
    have = store.stored_bytes(owner)
    if have + adding > max_stored_bytes or (adding == 0 and have >= max_stored_bytes):
        raise QuotaExceeded(f"{what} would take {owner!r} past the stored-bytes limit of {max_stored_bytes} "
                            f"(FREEFREE_MAX_STORED_BYTES; {have} bytes stored); delete some matrices first")
