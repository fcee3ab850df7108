"""Mode shapes at every grid: the absolute shapes xbar = T q of a case's first modes, as one compact array.

For modes q (R + M rows: the ERD rigid coordinates x_r, then the m-set), the absolute displacement of every
n-set DOF is (docs/method.md section 4)

    xbar = T q = X_nr x_r + x_n        (x_c = 0)

:func:`mode_shapes` evaluates it at the DOF of the chosen grids and arranges it as an array
``values[mode, grid, component]`` over the components the model has (translations 1-3, rotations 4-6;
scalar points, such as the modal coordinates of a Craig-Bampton part, are not grids and are left out).
A grid without one of the components reads NaN there. The free surface of a liquid (its f-set DOF: one
vertical displacement per surface grid) is listed apart, so a viewer can draw the surface heights.

:func:`even_grids` picks at most ``max_grids`` grids spread evenly over the model (one per cell of a
uniform grid of cells sized to hold that many), for models too large to draw whole.

:func:`encode` / :func:`decode` write and read the download: ``FFSHAPE1``, a little-endian uint32 header
length, the JSON header, zero padding to a multiple of 8 bytes, then the float32 values in C order.

Example
-------
>>> import numpy as np
>>> from freefree.shapes import decode, encode, even_grids
>>> xyz = np.array([[x, 0.0, 0.0] for x in range(10)])
>>> even_grids(xyz, 5).tolist()
[0, 3, 5, 7, 9]
>>> header, values = decode(encode({"modes": [1]}, np.ones((1, 2, 3), np.float32)))
>>> header["shape"], float(values.sum())
([1, 2, 3], 6.0)
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp

from .dofsets import DofTable
from .erd import absolute_shapes
from .errors import InputError

MAGIC = b"FFSHAPE1"
COMPONENTS = (1, 2, 3, 4, 5, 6)


@dataclass
class ShapeSet:
    """Mode shapes of one case: ``values[mode, grid, component]`` (float32; NaN where a grid lacks the
    component) at ``grids`` (ids, with their coordinates ``xyz``) over ``components``; ``surface`` the
    free-surface grids of a liquid (ids) and ``surface_heights[mode, i]`` their vertical displacement."""

    grids: np.ndarray
    xyz: np.ndarray
    components: list[int]
    values: np.ndarray
    n_grids_model: int
    surface: np.ndarray
    surface_xyz: np.ndarray
    surface_heights: np.ndarray

    def edges(self, grid_pairs: np.ndarray) -> list[list[int]]:
        """The pairs of ``grid_pairs`` (grid ids, k x 2) whose two grids are both here, as index pairs into
        ``grids`` (what a viewer draws as lines)."""
        if grid_pairs.size == 0:
            return []
        pos = np.searchsorted(self.grids, grid_pairs)
        pos = np.minimum(pos, self.grids.size - 1)
        here = (self.grids[pos] == grid_pairs).all(axis=1)
        return pos[here].tolist()

    def header(self) -> dict:
        """The JSON header of the download (without the modes' table, which the caller adds)."""
        return {"grids": self.grids.tolist(), "xyz": self.xyz.tolist(), "components": list(self.components),
                "n_grids_model": int(self.n_grids_model), "decimated": bool(self.grids.size < self.n_grids_model),
                "free_surface": {"grids": self.surface.tolist(), "xyz": self.surface_xyz.tolist(),
                                 "heights": self.surface_heights.tolist()}}


def even_grids(xyz: np.ndarray, max_grids: int) -> np.ndarray:
    """Indices (sorted) of at most ``max_grids`` of the points ``xyz`` (n x 3), spread evenly: the points
    are binned into cubic cells sized so that about ``max_grids`` cells are occupied, and the first point of
    each cell is kept. All of them when there are no more than ``max_grids``."""
    n = xyz.shape[0]
    if n <= max_grids:
        return np.arange(n)
    lo, span = xyz.min(axis=0), np.ptp(xyz, axis=0)
    dims = span > 1e-12 * max(float(span.max()), 1e-300)
    d = max(int(dims.sum()), 1)
    h = float(np.prod(span[dims])) ** (1.0 / d) / max_grids ** (1.0 / d) if dims.any() else 1.0
    for _ in range(60):
        cells = np.floor((xyz - lo) / h).astype(np.int64)
        _, first = np.unique(cells, axis=0, return_index=True)
        if first.size <= max_grids:
            return np.sort(first)
        h *= (first.size / max_grids) ** (1.0 / d) * 1.02
    return np.sort(first[:max_grids])


def mode_shapes(vectors: np.ndarray, X: sp.csr_matrix, m_rows: np.ndarray, dofs: DofTable, n_modes: int, *,
                max_grids: int, fluid_set: Optional[Sequence[tuple[int, int]]] = None) -> ShapeSet:
    """The absolute shapes xbar = T q of the first ``n_modes`` columns of ``vectors`` at (at most
    ``max_grids``) grids of ``dofs``; see the module docstring."""
    if n_modes < 1:
        raise InputError("eigen.shapes.modes: at least one mode")
    q = vectors[:, :min(n_modes, vectors.shape[1])]
    fluid_rows = np.zeros(dofs.size, dtype=bool)
    if fluid_set:
        fluid_rows[dofs.indices(fluid_set, what="fluid_set")] = True
    structural = (dofs.component > 0) & ~fluid_rows
    grid_ids, first = np.unique(dofs.grid[structural], return_index=True)
    grid_xyz = dofs.xyz[structural][first]
    keep = even_grids(grid_xyz, max_grids)
    grid_ids, grid_xyz = grid_ids[keep], grid_xyz[keep]
    components = sorted({int(c) for c in dofs.component[structural]} & set(COMPONENTS))
    values = np.full((q.shape[1], grid_ids.size, len(components)), np.nan, dtype=np.float32)
    gpos = {int(g): i for i, g in enumerate(grid_ids)}
    cpos = {c: j for j, c in enumerate(components)}
    rows = [r for r in np.flatnonzero(structural) if int(dofs.grid[r]) in gpos]
    rows = np.asarray(rows, dtype=np.int64)
    if rows.size:
        xbar = np.real(absolute_shapes(q, X, m_rows, rows))
        gi = np.array([gpos[int(g)] for g in dofs.grid[rows]])
        ci = np.array([cpos[int(c)] for c in dofs.component[rows]])
        values[:, gi, ci] = xbar.T.astype(np.float32)
    srows = np.flatnonzero(fluid_rows)
    heights = np.real(absolute_shapes(q, X, m_rows, srows)).T if srows.size else np.zeros((q.shape[1], 0))
    return ShapeSet(grids=grid_ids, xyz=grid_xyz, components=components, values=values,
                    n_grids_model=int(first.size), surface=dofs.grid[srows], surface_xyz=dofs.xyz[srows],
                    surface_heights=heights.astype(np.float32))


def encode(header: dict, values: np.ndarray) -> bytes:
    """The download: magic, header length, JSON header (with ``dtype`` and ``shape`` added), padding, data."""
    data = np.ascontiguousarray(values, dtype="<f4")
    text = json.dumps({**header, "dtype": "float32", "byte_order": "little", "shape": list(data.shape)},
                      allow_nan=False, separators=(",", ":")).encode("utf-8")
    pad = (-(len(MAGIC) + 4 + len(text))) % 8
    return MAGIC + struct.pack("<I", len(text) + pad) + text + b" " * pad + data.tobytes()


def decode(blob: bytes) -> tuple[dict, np.ndarray]:
    """(header, values) of a download written by :func:`encode`."""
    if blob[:len(MAGIC)] != MAGIC:
        raise InputError("not a freefree mode-shape file (magic bytes missing)")
    (length,) = struct.unpack("<I", blob[len(MAGIC):len(MAGIC) + 4])
    start = len(MAGIC) + 4
    header = json.loads(blob[start:start + length].decode("utf-8"))
    values = np.frombuffer(blob, dtype="<f4", offset=start + length).reshape(header["shape"])
    return header, values
