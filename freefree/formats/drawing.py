"""A model's drawing: its element connectivity as grid ids, for viewers (it takes no part in the analysis).

CSV with the header ``g1,g2,g3,g4``: one element per row, two grids for a line element (a beam, a bar, a
spring), three for a triangle, four for a quadrilateral (the unused columns empty). A file of grid pairs may
use the header ``grid_a,grid_b`` instead.

Example
-------
>>> from freefree.formats.drawing import Drawing
>>> d = Drawing.from_csv_text("g1,g2,g3,g4\\n1,2,,\\n2,3,4,5\\n")
>>> d.elements.tolist()
[[1, 2, -1, -1], [2, 3, 4, 5]]
>>> d.edges().tolist()
[[1, 2], [2, 3], [2, 5], [3, 4], [4, 5]]
"""
from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..dofsets import MAX_GRID_ID, csv_rows
from ..errors import InputError, shown

HEADERS = (["g1", "g2", "g3", "g4"], ["grid_a", "grid_b"])
MAX_BYTES = 256 * 1024 * 1024


@dataclass
class Drawing:
    """Elements as rows of 4 grid ids (-1 where a line or triangle has fewer)."""

    elements: np.ndarray

    @classmethod
    def of(cls, rows: Iterable[Sequence[int]]) -> "Drawing":
        """From rows of 2 to 4 grid ids."""
        out = []
        for r in rows:
            r = [int(g) for g in r]
            out.append(r + [-1] * (4 - len(r)))
        return cls(np.array(out, dtype=np.int64).reshape(-1, 4))

    @classmethod
    def from_csv_text(cls, text: str, source: str = "drawing") -> "Drawing":
        rows_read = csv_rows(csv.reader(io.StringIO(text, newline="")), source, "grid ids g1,g2,g3,g4")
        first = next(rows_read, None)
        if first is None:
            raise InputError(f"{source}: empty file; expected a CSV header g1,g2,g3,g4")
        header = [h.strip().lower() for h in first[1]]
        if header not in HEADERS:
            raise InputError(f"{source}: header is {shown(header)}; expected g1,g2,g3,g4 (or grid_a,grid_b)")
        rows = []
        for lineno, row in rows_read:
            cells = [c.strip() for c in row]
            while cells and not cells[-1]:
                cells.pop()
            if not cells:
                continue
            if not 2 <= len(cells) <= len(header) or "" in cells:
                raise InputError(f"{source} line {lineno}: expected 2 to {len(header)} grid ids (a line, a triangle "
                                 f"or a quad), got {shown(row)}")
            try:
                ids = [int(c) for c in cells]
            except ValueError:
                raise InputError(f"{source} line {lineno}: cannot read {shown(row)} as grid ids") from None
            if not all(1 <= g <= MAX_GRID_ID for g in ids):
                raise InputError(f"{source} line {lineno}: grid ids must be 1 to {MAX_GRID_ID}, got {ids}")
            rows.append(ids)
        return cls.of(rows)

    def to_csv(self) -> str:
        lines = ["g1,g2,g3,g4"] + [",".join(str(int(g)) if g > 0 else "" for g in row) for row in self.elements]
        return "\n".join(lines) + "\n"

    def edges(self) -> np.ndarray:
        """The distinct undirected edges (k x 2, smaller id first, sorted): a line element, and the sides of
        triangles and quads."""
        pairs = []
        for row in self.elements:
            ids = [int(g) for g in row if g > 0]
            if len(ids) == 2:
                pairs.append(ids)
            else:
                pairs += [[ids[i], ids[(i + 1) % len(ids)]] for i in range(len(ids))]
        if not pairs:
            return np.zeros((0, 2), dtype=np.int64)
        e = np.sort(np.array(pairs, dtype=np.int64), axis=1)
        return np.unique(e, axis=0)

    def __add__(self, other: "Drawing") -> "Drawing":
        return Drawing(np.vstack([self.elements, other.elements]))


def read_drawing(path: str | os.PathLike, *, label: str | None = None) -> Drawing:
    from .matrices import read_csv_text
    label = label or Path(path).name
    return Drawing.from_csv_text(read_csv_text(path, label, "drawing (g1,g2,g3,g4)", MAX_BYTES), source=label)


def write_drawing(path: str | os.PathLike, drawing: Drawing) -> None:
    Path(path).write_text(drawing.to_csv())


def csv_kind(head: bytes) -> str:
    """"drawing" or "dof_table" from a CSV file's first bytes (its header row)."""
    first = head.decode("utf-8-sig", errors="replace").splitlines()[0:1]
    cells = [c.strip().lower() for c in first[0].split(",")] if first else []
    return "drawing" if cells in HEADERS else "dof_table"
