"""Validation errors of a job spec as one line a person can act on: locations in the spec's own terms (the
union's job-type tag dropped), unknown fields first with the closest valid name."""
from __future__ import annotations

import difflib
from typing import Any, Sequence

from pydantic import BaseModel

from schemas.spec import JOB_TYPES


def spec_error_location(loc: tuple) -> list[str]:
    """A validation error's location without the job-type tag the union puts first (``analysis.model.mass``
    -> ``model.mass``), as the spec's own fields."""
    parts = [str(p) for p in loc]
    return parts[1:] if parts and parts[0] in JOB_TYPES else parts


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation holds (through Optional, list, dict, tuple, Annotated, unions)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in getattr(annotation, "__args__", ()) or () for m in _models_in(arg)]


def field_names_at(loc: Sequence[str]) -> list[str]:
    """The field names a spec takes at ``loc`` (a location without the job-type tag: ``("model",)`` gives
    ModelSpec's fields); [] when ``loc`` does not lead to a model."""
    parts = list(loc)
    candidates: list[type[BaseModel]] = list(JOB_TYPES.values())
    for p in parts:
        holding = [m for m in candidates if p in m.model_fields]
        if holding:
            candidates = [x for m in holding for x in _models_in(m.model_fields[p].annotation)]
        # else: a list index or a dict key (a K^g name): the items are of the container's models
        if not candidates:
            return []
    return sorted({f for m in candidates for f in m.model_fields})


def spec_errors_message(errors: Sequence[dict], limit: int = 3) -> str:
    """One line for a spec's validation errors (locations without the job-type tag): unknown fields first,
    each with the closest valid name, then the others; ``(and N more)`` past ``limit``."""
    def where(e: dict) -> list[str]:
        return spec_error_location(tuple(e.get("loc", ())))

    def line(e: dict) -> str:
        loc = where(e)
        text = ".".join(loc) or "spec"
        if len(text) > 200:                 # an unknown key may be megabytes long
            text = text[:200] + f"... ({len(text):,} characters)"
        if e.get("type") == "extra_forbidden" and loc:
            close = difflib.get_close_matches(loc[-1], field_names_at(loc[:-1]), n=1, cutoff=0.6)
            return f"{text}: unknown field" + (f" (did you mean {close[0]!r}?)" if close else "")
        return f"{text}: {e.get('msg', 'invalid')}"
    ordered = sorted(errors, key=lambda e: e.get("type") != "extra_forbidden")
    shown = "; ".join(line(e) for e in ordered[:limit])
    return shown + (f" (and {len(ordered) - limit} more)" if len(ordered) > limit else "")
