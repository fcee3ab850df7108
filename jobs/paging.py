"""Keyset pagination: a page token names the last row of the page before (its created time and id), so the
next page is an indexed range read however deep it is (an offset reads and skips every row before it)."""
from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from typing import Optional

from sqlalchemy import ColumnElement, and_, or_


class BadPageToken(ValueError):
    pass


@dataclass(frozen=True)
class Cursor:
    created_at: str
    id: str

    def token(self) -> str:
        raw = json.dumps([self.created_at, self.id], separators=(",", ":")).encode()
        return base64.urlsafe_b64encode(raw).decode().rstrip("=")

    @classmethod
    def parse(cls, token: str) -> "Cursor":
        try:
            raw = base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))
            created_at, id_ = json.loads(raw)
            if not (isinstance(created_at, str) and isinstance(id_, str)) or len(created_at) > 40 or len(id_) > 40:
                raise ValueError
        except (ValueError, TypeError):
            raise BadPageToken(f"page_token {token[:60]!r} is not one this service gave out") from None
        return cls(created_at, id_)

    def before(self, created_col, id_col) -> ColumnElement:
        """Rows after this one in newest-first order."""
        return or_(created_col < self.created_at, and_(created_col == self.created_at, id_col < self.id))


def next_cursor(rows: list[dict], limit: int, more: bool) -> Optional[str]:
    """The token of the page after ``rows`` (None on the last page)."""
    if not more or not rows:
        return None
    last = rows[min(limit, len(rows)) - 1]
    return Cursor(last["created_at"], last["id"]).token()
