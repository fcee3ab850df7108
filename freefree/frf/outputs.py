"""Outputs and their recovery: DOF and OTM outputs, stacked into one row map S on q.

Outputs: the absolute displacement xbar at DOF rows, velocity i w xbar, acceleration -w^2 xbar; an output
transformation matrix (OTM, n_out x N) acts on the absolute displacement, velocity or acceleration vector of
the n-set. Every output is a row map S (n_s x (R+M)) applied to q:  S = [OTM X_nr, OTM[:, m]], so only the
needed rows are ever formed (modal: (S Phi) eta; direct: S q per frequency).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..dofsets import describe_dof
from ..errors import InputError
from .grid import TWO_PI

QUANTITIES = ("displacement", "velocity", "acceleration")


@dataclass(frozen=True)
class Output:
    """An output: rows y = sum over terms of OTM_j applied to the absolute quantity_j vector of the n-set.

    ``terms`` is ((quantity, matrix (n_out x N)), ...); a DOF output is a selection matrix with one 1 per row.
    """

    name: str
    terms: tuple
    unit: str = ""
    labels: tuple = ()

    @property
    def quantity(self) -> str:
        return "+".join(q for q, _ in self.terms)

    @property
    def n_rows(self) -> int:
        return int(self.terms[0][1].shape[0])


def _check_quantity(quantity: str, what: str) -> str:
    if quantity not in QUANTITIES:
        raise InputError(f"{what}.quantity: expected one of {list(QUANTITIES)}, got {quantity!r}")
    return quantity


def dof_output(name: str, dofs, dof, quantity: str = "acceleration", unit: str = "",
               what: str | None = None) -> Output:
    """Absolute ``quantity`` at one DOF [grid, component] (or a list of them, one row each)."""
    tag = what or f"frf.outputs[{name}]"
    _check_quantity(quantity, tag)
    entries = [dof] if len(dof) and np.isscalar(dof[0]) else list(dof)
    rows = dofs.indices(entries, what=f"{tag}.dof")
    S = sp.csr_matrix((np.ones(rows.size), (np.arange(rows.size), rows)), shape=(rows.size, dofs.size))
    labels = tuple(describe_dof(dofs.grid[r], dofs.component[r]) for r in rows)
    return Output(name, ((quantity, S),), unit, labels)


def otm_output(name: str, otm, n_dof: int, quantity: str | Sequence[str] = "acceleration",
               unit: str = "", what: str | None = None) -> Output:
    """An output transformation matrix (OTM/DRM, n_out x N) acting on the absolute ``quantity`` vector.
    ``otm`` may also be a dict {quantity: matrix} whose terms add (e.g. an interface force M_ia a + K_id d).
    The column count must be N (the model's DOF); otherwise an :class:`InputError` names the output."""
    tag = what or f"frf.outputs[{name}]"
    items = list(otm.items()) if isinstance(otm, dict) else [(quantity, otm)]
    terms, n_out = [], None
    for q, A in items:
        _check_quantity(q, tag)
        A = A if sp.issparse(A) else np.atleast_2d(np.asarray(A, dtype=float))
        if A.ndim != 2 or A.shape[1] != n_dof:
            raise InputError(f"{tag}.otm: the output transformation matrix must have {n_dof} columns (one per "
                             f"DOF of the model), got shape {A.shape}")
        if n_out is not None and A.shape[0] != n_out:
            raise InputError(f"{tag}.otm: every term must have the same number of rows ({n_out}), "
                             f"got {A.shape[0]}")
        if not (np.all(np.isfinite(A.data)) if sp.issparse(A) else np.all(np.isfinite(A))):
            raise InputError(f"{tag}.otm: the matrix has non-finite entries")
        n_out = A.shape[0]
        terms.append((q, sp.csr_matrix(A)))
    if n_out is None or n_out == 0:
        raise InputError(f"{tag}.otm: the output transformation matrix has no rows")
    return Output(name, tuple(terms), unit, tuple(f"row {i + 1}" for i in range(n_out)))


@dataclass
class Recovery:
    """All outputs as one stacked row map S (n_s x (R+M)) on q, S = [OTM X_nr, OTM[:, m]] per term."""

    S: sp.csr_matrix
    outputs: list
    slices: list           # per output: [(quantity, slice of S rows), ...]

    def combine(self, Z: np.ndarray, freqs_hz: np.ndarray) -> list[np.ndarray]:
        """Per output the (n_out x n_freq) complex values from Z = S q (displacement level):
        velocity = i w (.), acceleration = -w^2 (.)."""
        w = TWO_PI * np.asarray(freqs_hz, dtype=float)
        out = []
        for sl in self.slices:
            y = None
            for q, s in sl:
                term = Z[s] * quantity_factor(q, w)[None, :]
                y = term if y is None else y + term
            out.append(y)
        return out


def quantity_factor(quantity: str, omega: np.ndarray) -> np.ndarray:
    """1 (displacement), i w (velocity), -w^2 (acceleration)."""
    w = np.asarray(omega, dtype=float)
    if quantity == "displacement":
        return np.ones(w.shape, dtype=complex)
    if quantity == "velocity":
        return 1j * w
    if quantity == "acceleration":
        return (-w * w).astype(complex)
    raise InputError(f"unknown output quantity {quantity!r}")


def recovery(outputs: Sequence[Output], X: sp.spmatrix, m_rows: np.ndarray) -> Recovery:
    """Stack the row maps of all outputs: each term's OTM (n_out x N) becomes [OTM X_nr, OTM[:, m]]."""
    blocks, slices, start = [], [], 0
    X = sp.csr_matrix(X)
    m_rows = np.asarray(m_rows)
    for o in outputs:
        sl = []
        for q, A in o.terms:
            A = sp.csr_matrix(A)
            blocks.append(sp.hstack([A @ X, A[:, m_rows]], format="csr"))
            sl.append((q, slice(start, start + A.shape[0])))
            start += A.shape[0]
        slices.append(sl)
    n = X.shape[1] + m_rows.size
    S = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((0, n))
    return Recovery(S, list(outputs), slices)
