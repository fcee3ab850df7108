"""A reduced part (:class:`freefree.substructures.ReducedPart`) as one ``.npz`` file and back, bit for bit.

A reduction made by one process (a worker's task per part, or an earlier job) is read by another that
assembles the system, so every field of the CB model travels: the CB matrices, the boundary DOF table, the
kept modes' eigenvalues and damping, the reduced extra matrices (K^g, damping, mass blocks) and projected
columns by name, the recovery matrix and its DOF, the modal rigid rows, and the ERD-form addition in CB
coordinates. Arrays are stored as they are (no pickle: a file read back cannot run code); the names, counts
and lists ride in a JSON header. Writing to a file object only: where and how atomically is the caller's.

Example
-------
>>> import io
>>> import numpy as np
>>> from freefree.dofsets import DofTable
>>> from freefree.substructures import SubstructureInput, ReduceSettings, reduce_part
>>> K = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
>>> sub = SubstructureInput("s", DofTable([1, 2, 3], [1, 1, 1], np.zeros((3, 3))), K, np.eye(3),
...                         reduce=ReduceSettings(boundary=[[1, 1]], n_modes=2))
>>> part = reduce_part(sub)
>>> buf = io.BytesIO(); write_reduced(part, buf); _ = buf.seek(0)
>>> back = read_reduced(buf)
>>> bool(np.array_equal(back.cb.K, part.cb.K)), back.cb.n_modes
(True, 2)
"""
from __future__ import annotations

import json
from typing import BinaryIO, Optional

import numpy as np
import scipy.sparse as sp

from .cb import CBModel
from .dofsets import DofTable
from .errors import InputError
from .substructures import ReducedPart

FORMAT = 1          # the header's "format": a file of another layout is refused, not misread


def _dofs(arrays: dict, prefix: str, table: Optional[DofTable]) -> Optional[str]:
    if table is None:
        return None
    arrays[f"{prefix}.grid"], arrays[f"{prefix}.component"], arrays[f"{prefix}.xyz"] = \
        table.grid, table.component, table.xyz
    return prefix


def write_reduced(part: ReducedPart, f: BinaryIO) -> None:
    """Write ``part`` to the open binary file ``f`` (one uncompressed .npz)."""
    cb = part.cb
    arrays: dict[str, np.ndarray] = {"K": np.asarray(cb.K), "M": np.asarray(cb.M),
                                     "eigenvalues": np.asarray(cb.eigenvalues),
                                     "reference_point": np.asarray(cb.reference_point, dtype=float)}
    header = {"format": FORMAT, "name": cb.name, "n_modes": int(cb.n_modes), "n_residual": int(cb.n_residual),
              "n_rigid_residual": int(cb.n_rigid_residual),
              "residual_dofs": [list(map(int, d)) for d in cb.residual_dofs],
              "dropped_residual_dofs": [list(map(int, d)) for d in cb.dropped_residual_dofs],
              "boundary": _dofs(arrays, "boundary", cb.boundary),
              "output_dofs": _dofs(arrays, "output_dofs", cb.output_dofs), "extra": [], "projected": []}
    for what, table in (("extra", cb.extra), ("projected", cb.projected)):
        for i, (k, A) in enumerate(table.items()):
            header[what].append(k)
            arrays[f"{what}.{i}"] = np.asarray(A.toarray() if sp.issparse(A) else A)
    for k in ("damping", "rigid_q", "dtm"):
        if getattr(cb, k) is not None:
            arrays[k] = np.asarray(getattr(cb, k))
    if part.erd_form is not None:
        A = sp.csr_matrix(part.erd_form)
        arrays.update({"erd.data": A.data, "erd.indices": A.indices, "erd.indptr": A.indptr,
                       "erd.shape": np.asarray(A.shape, dtype=np.int64)})
    np.savez(f, header=np.asarray(json.dumps(header)), **arrays)


def _table(z, prefix: Optional[str]) -> Optional[DofTable]:
    return None if prefix is None else DofTable(z[f"{prefix}.grid"], z[f"{prefix}.component"], z[f"{prefix}.xyz"])


def read_reduced(f: BinaryIO) -> ReducedPart:
    """The part :func:`write_reduced` wrote to ``f``; an InputError for a file of another layout."""
    with np.load(f, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        if header.get("format") != FORMAT:
            raise InputError(f"reduced part: format {header.get('format')!r}, this version reads {FORMAT}")
        opt = {k: (z[k] if k in z.files else None) for k in ("damping", "rigid_q", "dtm")}
        cb = CBModel(K=z["K"], M=z["M"], boundary=_table(z, header["boundary"]), n_modes=header["n_modes"],
                     n_residual=header["n_residual"], eigenvalues=z["eigenvalues"],
                     extra={k: z[f"extra.{i}"] for i, k in enumerate(header["extra"])},
                     projected={k: z[f"projected.{i}"] for i, k in enumerate(header["projected"])},
                     n_rigid_residual=header["n_rigid_residual"], output_dofs=_table(z, header["output_dofs"]),
                     residual_dofs=[tuple(d) for d in header["residual_dofs"]],
                     dropped_residual_dofs=[tuple(d) for d in header["dropped_residual_dofs"]],
                     reference_point=z["reference_point"], name=header["name"], **opt)
        erd = None
        if "erd.data" in z.files:
            erd = sp.csr_matrix((z["erd.data"], z["erd.indices"], z["erd.indptr"]), shape=tuple(z["erd.shape"]))
    return ReducedPart(cb, erd)


__all__ = ["write_reduced", "read_reduced"]
