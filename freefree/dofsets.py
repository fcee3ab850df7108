"""DOF tables and DOF sets (docs/method.md section 2).

A model's DOF table lists, in matrix order, every degree of freedom of the n-set as
(grid, component, x, y, z): components 1-3 are translations, 4-6 rotations, and (x, y, z) are the
grid's coordinates in the basic frame. Component 0 is a scalar point (a modal coordinate of a
Craig-Bampton model, an extra point): it has no geometry and does not move under rigid motion. A DOF set (the c-set, the fluid set f, output DOF, ...) is a
list of (grid, component) pairs.

Example
-------
>>> import numpy as np
>>> t = DofTable(grid=[1, 1, 2, 2], component=[2, 6, 2, 6],
...              xyz=[[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]])
>>> t.indices([(2, 2), (1, 6)]).tolist()
[2, 1]
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from .errors import InputError, shown

MAX_GRID_ID = 2 ** 31 - 1            # grid ids are positive 32-bit integers (Nastran: 1 to 99,999,999)

COMPONENT_NAMES = {
    0: "scalar point",
    1: "translation x",
    2: "translation y",
    3: "translation z",
    4: "rotation about x",
    5: "rotation about y",
    6: "rotation about z",
}


def describe_dof(grid: int, component: int) -> str:
    """Human-readable name of a DOF, e.g. ``grid 11 component 2 (translation y)``."""
    name = COMPONENT_NAMES.get(int(component), "unknown component")
    return f"grid {int(grid)} component {int(component)} ({name})"


@dataclass(frozen=True)
class DofTable:
    """The n-set in matrix order: ``grid[i]``, ``component[i]`` and ``xyz[i]`` describe row i."""

    grid: np.ndarray
    component: np.ndarray
    xyz: np.ndarray
    _index: dict = field(init=False, repr=False, compare=False)

    def __init__(self, grid: Sequence[int], component: Sequence[int], xyz: Sequence[Sequence[float]]):
        g = np.asarray(grid, dtype=np.int64).reshape(-1)
        c = np.asarray(component, dtype=np.int64).reshape(-1)
        x = np.asarray(xyz, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] != g.size or c.size != g.size:
            raise InputError(
                "dof_table: expected columns grid, component, x, y, z with one row per DOF; "
                f"got {g.size} grids, {c.size} components and coordinates of shape {x.shape}")
        if g.size == 0:
            raise InputError("dof_table: the table is empty; expected one row per DOF")
        bad = np.flatnonzero((c < 0) | (c > 6))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"dof_table row {i + 1}: component {int(c[i])} of grid {int(g[i])} "
                             "is not in 0..6 (0: scalar point, 1-3 translations, 4-6 rotations)")
        if not np.all(np.isfinite(x)):
            i = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
            raise InputError(f"dof_table row {i + 1}: coordinates of grid {int(g[i])} are not finite")
        index: dict[tuple[int, int], int] = {}
        for i, key in enumerate(zip(g.tolist(), c.tolist())):
            if key in index:
                raise InputError(f"dof_table row {i + 1}: duplicate DOF {describe_dof(*key)} "
                                 f"(first at row {index[key] + 1})")
            index[key] = i
        # grids must have one position
        order = np.lexsort((c, g))
        gs, xs = g[order], x[order]
        same = gs[1:] == gs[:-1]
        moved = same & np.any(np.abs(xs[1:] - xs[:-1]) > 1e-9 * (1.0 + np.abs(xs[1:])), axis=1)
        if np.any(moved):
            k = int(np.flatnonzero(moved)[0])
            raise InputError(f"dof_table: grid {int(gs[k])} is listed at two different positions "
                             f"{xs[k].tolist()} and {xs[k + 1].tolist()}")
        g.setflags(write=False), c.setflags(write=False), x.setflags(write=False)
        object.__setattr__(self, "grid", g)
        object.__setattr__(self, "component", c)
        object.__setattr__(self, "xyz", x)
        object.__setattr__(self, "_index", index)

    def __len__(self) -> int:
        return int(self.grid.size)

    @property
    def size(self) -> int:
        return int(self.grid.size)

    def has(self, grid: int, component: int) -> bool:
        """Whether (grid, component) is a DOF of the table."""
        return (int(grid), int(component)) in self._index

    def index(self, grid: int, component: int, what: str = "DOF") -> int:
        """Row of one DOF; an :class:`InputError` naming ``what`` if it is not in the table."""
        try:
            return self._index[(int(grid), int(component))]
        except KeyError:
            if not 0 <= int(component) <= 6:
                raise InputError(f"{what}: component {component} of grid {grid} is not in 0..6") from None
            if int(grid) not in set(self.grid.tolist()):
                raise InputError(f"{what}: grid {int(grid)} is not in the DOF table") from None
            raise InputError(f"{what}: {describe_dof(grid, component)} is not in the DOF table") from None

    def indices(self, dofs: Iterable[Sequence[int]], what: str = "DOF set") -> np.ndarray:
        """Rows of a DOF set, in the set's order. Duplicates in the set are an error."""
        rows = []
        seen: set[tuple[int, int]] = set()
        for entry in dofs:
            if len(entry) != 2:
                raise InputError(f"{what}: each entry must be [grid, component], got {list(entry)}")
            key = (int(entry[0]), int(entry[1]))
            if key in seen:
                raise InputError(f"{what}: {describe_dof(*key)} is listed twice")
            seen.add(key)
            rows.append(self.index(*key, what=what))
        return np.asarray(rows, dtype=np.int64)

    def subset(self, rows: np.ndarray) -> "DofTable":
        rows = np.asarray(rows, dtype=np.int64)
        return DofTable(self.grid[rows], self.component[rows], self.xyz[rows])

    def grid_position(self, grid: int) -> np.ndarray:
        rows = np.flatnonzero(self.grid == int(grid))
        if rows.size == 0:
            raise InputError(f"grid {int(grid)} is not in the DOF table")
        return self.xyz[rows[0]].copy()

    # ---- CSV ------------------------------------------------------------------------------------
    def to_csv(self) -> str:
        out = io.StringIO()
        out.write("grid,component,x,y,z\n")
        for g, c, (x, y, z) in zip(self.grid.tolist(), self.component.tolist(), self.xyz.tolist()):
            out.write(f"{g},{c},{x!r},{y!r},{z!r}\n")
        return out.getvalue()

    @classmethod
    def from_csv_text(cls, text: str, source: str = "dof_table") -> "DofTable":
        """Parse ``grid,component,x,y,z`` CSV with a header row. The rows go to numpy's parser (a 300k-DOF
        table in 0.4 s where a row-by-row read takes 0.85 s); a table it does not read as five plain columns
        of integers and numbers (quotes, blank or extra cells, a bad value) is read row by row, which names
        the line at fault."""
        reader = csv.reader(io.StringIO(text, newline=""))     # \n, \r\n or \r
        header = next(csv_rows(reader, source, "grid,component,x,y,z"), (1, None))[1]
        if header is None:
            raise InputError(f"{source}: empty file; expected a CSV header grid,component,x,y,z")
        names = [h.strip().lower() for h in header]
        expected = ["grid", "component", "x", "y", "z"]
        if names != expected:
            raise InputError(f"{source}: header is {shown(header)}; expected grid,component,x,y,z")
        line = _HEADER_LINE.match(text)          # ended by \n or \r\n (a lone \r: the row reader)
        fast = None if line is None else _plain_rows(text[line.end():])
        if fast is not None:
            return cls._checked(source, *fast)
        return cls._read_rows(reader, source)

    @classmethod
    def _checked(cls, source: str, grid, comp, xyz) -> "DofTable":
        try:
            return cls(grid, comp, xyz)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
        except OverflowError:
            raise InputError(f"{source}: a component is beyond 64-bit integers; expected 0..6") from None

    @classmethod
    def _read_rows(cls, reader, source: str) -> "DofTable":
        """The rows after the header, one by one; the first that cannot be read is named by its line."""
        grid, comp, xyz = [], [], []
        for lineno, row in csv_rows(reader, source, "grid,component,x,y,z"):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != 5:
                raise InputError(f"{source} line {lineno}: expected 5 columns grid,component,x,y,z, "
                                 f"got {len(row)}")
            try:
                grid.append(int(row[0]))
                comp.append(int(row[1]))
                xyz.append([float(v) for v in row[2:5]])
            except ValueError:
                raise InputError(f"{source} line {lineno}: cannot read {shown(row)} as "
                                 "integer grid, integer component and three numbers") from None
            if not 1 <= grid[-1] <= MAX_GRID_ID:
                raise InputError(f"{source} line {lineno}: grid id {grid[-1]} is not a grid id; expected 1 to "
                                 f"{MAX_GRID_ID}")
        if not grid:
            raise InputError(f"{source}: no DOF rows after the header")
        return cls._checked(source, grid, comp, xyz)


def csv_rows(reader, source: str, expected: str):
    """(line number, cells) of each row a csv reader gives; a row it cannot read (a field over the csv
    module's limit) is an InputError naming its line and what the file should hold (``expected``)."""
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise InputError(f"{source} line {reader.line_num}: not a CSV row of {expected} ({exc})") from None
        yield reader.line_num, row


def _plain_rows(body: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(grid, component, xyz) of CSV rows that are five plain cells each, two integers (ASCII digits) and
    three numbers, by numpy's parser; None where the row-by-row reader must look (quotes, blank or extra
    cells, a value that is not a number, a grid id out of range, a line longer than the csv module reads,
    no rows): it names the line."""
    if '"' in body or not body.strip():
        return None
    if max(map(len, body.split("\n"))) > csv.field_size_limit():
        return None
    try:
        ints = np.loadtxt(io.StringIO(body), delimiter=",", usecols=(0, 1), dtype=np.int64, comments=None,
                          ndmin=2)
        xyz = np.loadtxt(io.StringIO(body), delimiter=",", usecols=(2, 3, 4), dtype=float, comments=None,
                         ndmin=2)
    except ValueError:
        return None
    rows = ints.shape[0]
    # every row read has at least five cells (a shorter one fails usecols), more than four commas in all is
    # a row with more, and each row starts with two integer literals (so no "1.5" was read as an integer)
    if rows == 0 or xyz.shape[0] != rows or body.count(",") != 4 * rows or \
            sum(1 for _ in _TWO_INTEGERS.finditer(body)) != rows:
        return None
    grid = ints[:, 0]
    if grid.min() < 1 or grid.max() > MAX_GRID_ID:
        return None
    return grid, ints[:, 1], xyz


_HEADER_LINE = re.compile(r"[^\r\n]*\r?\n")
_TWO_INTEGERS = re.compile(r"^[ \t]*[+-]?[0-9]+[ \t]*,[ \t]*[+-]?[0-9]+[ \t]*,", re.MULTILINE)
