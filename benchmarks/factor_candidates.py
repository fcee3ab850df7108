"""Factorizations measured side by side behind the same eigen solver (benchmarks/factorizations.py).

Each is a callable ``(A, symmetric) -> Factor`` (freefree.factor's protocol: ``solve(b, transpose)``,
``n_negative``, ``factor_nnz``, ``backend``), passed to :class:`freefree.shift_invert.BorderedShiftInvert` as its
backend. freefree's own: PARDISO and SuperLU (with the MMD(A'+A), COLAMD or METIS nested-dissection
ordering). Optional, where installed: CHOLMOD (scikit-sparse), MUMPS (python-mumps), cholespy.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import scipy.sparse as sp

from freefree.factor import PardisoFactor, SuperLUFactor, pardiso_available


class CholmodFactor:
    """CHOLMOD supernodal Cholesky (scikit-sparse); K - sigma M is positive definite at the shift."""

    backend = "cholmod"

    def __init__(self, A, symmetric: bool):
        from sksparse.cholmod import cholesky
        self._f = cholesky(sp.csc_matrix(A))
        L = self._f.L()
        self.factor_nnz = int(L.nnz)
        self.n_negative = 0

    def solve(self, b, transpose=False):
        return self._f(np.asarray(b, dtype=float))


class MumpsFactor:
    """MUMPS (python-mumps, sequential), symmetric mode."""

    backend = "mumps"

    def __init__(self, A, symmetric: bool):
        import mumps
        self._ctx = mumps.Context()
        self._ctx.set_matrix(sp.triu(A, format="coo") if symmetric else sp.coo_matrix(A), symmetric=symmetric)
        self._ctx.factor(ordering="metis")
        self.factor_nnz = None
        self.n_negative = None

    def solve(self, b, transpose=False):
        return self._ctx.solve(np.asarray(b, dtype=float))


class CholespyFactor:
    """cholespy (CHOLMOD behind nanobind, float64)."""

    backend = "cholespy"

    def __init__(self, A, symmetric: bool):
        from cholespy import CholeskySolverD, MatrixType
        A = sp.csc_matrix(A)
        self.n = A.shape[0]
        self._s = CholeskySolverD(self.n, A.indptr.astype(np.int32), A.indices.astype(np.int32), A.data,
                                  MatrixType.CSC)
        self.factor_nnz = None
        self.n_negative = 0

    def solve(self, b, transpose=False):
        b = np.asarray(b, dtype=float)
        B = np.ascontiguousarray(b.reshape(self.n, -1))
        X = np.zeros_like(B)
        self._s.solve(B, X)
        return X.reshape(b.shape)


def superlu(ordering: str):
    def make(A, symmetric):
        return SuperLUFactor(A, symmetric, ordering=ordering)
    make.__name__ = f"superlu-{ordering}"
    return make


def candidates() -> dict:
    """name -> factory, for every candidate installed here."""
    out = {}
    if pardiso_available():
        out["PARDISO (MKL, pypardiso)"] = lambda A, s: PardisoFactor(A, s)
    if importlib.util.find_spec("sksparse") is not None:
        out["CHOLMOD (scikit-sparse)"] = CholmodFactor
    if importlib.util.find_spec("mumps") is not None:
        out["MUMPS (python-mumps)"] = MumpsFactor
    if importlib.util.find_spec("cholespy") is not None:
        out["CHOLMOD (cholespy)"] = CholespyFactor
    if importlib.util.find_spec("pymetis") is not None:
        out["SuperLU + METIS ND (pymetis)"] = superlu("metis")
    out["SuperLU, MMD(A'+A)"] = superlu("mmd")
    out["SuperLU, COLAMD"] = superlu("colamd")
    return out
