"""Record times: UTC ISO-8601 with microseconds (a fixed width, so they sort and compare as text)."""
from __future__ import annotations

import datetime as _dt
from typing import Optional


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


def ago(seconds: float) -> str:
    return (_dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(seconds=seconds)).isoformat(timespec="microseconds")


def parse_time(s: Optional[str]) -> Optional[_dt.datetime]:
    return _dt.datetime.fromisoformat(s) if s else None
