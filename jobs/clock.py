"""Record times: UTC ISO-8601 with microseconds (a fixed width, so they sort and compare as text).

A *clock* is a callable that returns the present in that form: :func:`now`, or a :class:`ManualClock` that
a test sets and moves (code that ages records, :mod:`jobs.retention`, takes one)."""
from __future__ import annotations

import datetime as _dt
from typing import Callable, Optional

Clock = Callable[[], str]


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


def ago(seconds: float) -> str:
    return (_dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(seconds=seconds)).isoformat(timespec="microseconds")


def parse_time(s: Optional[str]) -> Optional[_dt.datetime]:
    return _dt.datetime.fromisoformat(s) if s else None


def shift(t: str, seconds: float) -> str:
    """The time ``seconds`` after ``t`` (before it, when negative), in the record form."""
    return (parse_time(t) + _dt.timedelta(seconds=seconds)).astimezone(_dt.timezone.utc) \
        .isoformat(timespec="microseconds")


class ManualClock:
    """A clock that stands still until it is moved: ``clock.advance(days=31)``."""

    def __init__(self, start: Optional[str] = None):
        self.t = start or now()

    def __call__(self) -> str:
        return self.t

    def advance(self, days: float = 0.0, seconds: float = 0.0) -> str:
        self.t = shift(self.t, days * 86400.0 + seconds)
        return self.t
