"""Sparse factorizations behind the control solve and the shift-invert eigen solves.

The factorization decides the speed of a sparse eigen solve (benchmarks/factorizations.py, measured on a
hex solid, a truss lattice and a shell cylinder): PARDISO (MKL, through ``pypardiso``, a default dependency
on x86-64 Linux and Windows; symmetric-indefinite mode) is the fastest of PARDISO, CHOLMOD, MUMPS and
SuperLU, and reports the inertia of K - sigma M (a Sturm count). Elsewhere SuperLU serves, in symmetric
mode with METIS's nested-dissection ordering (``pymetis``, a default dependency with wheels everywhere),
which on every family measured beats scipy's default COLAMD ordering; MMD(A'+A) where pymetis is missing.
General (follower) and complex (direct FRF) matrices take the same ordering with threshold partial pivoting.
The memory a factor will need is checked against what is available before it is allocated.

>>> import scipy.sparse as sp, numpy as np
>>> A = sp.csr_matrix(np.array([[4.0, 1.0], [1.0, -3.0]]))
>>> f = factorize(A, symmetric=True, backend="superlu")
>>> np.allclose(A @ f.solve(np.array([1.0, 2.0])), [1.0, 2.0]), f.n_negative
(True, 1)
"""
from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
import sys
import warnings
import weakref
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SolverError

# SuperLU's factor is at least this many times the matrix's entries before it is tried (memory check)
SUPERLU_FILL_GUESS = 4
# factors with more stored entries than this do not have their U diagonal extracted for the inertia
SUPERLU_INERTIA_MAX_NNZ = 30_000_000


@dataclass(eq=False)
class FillOrdering:
    """The fill-reducing permutation (METIS nested dissection) one factorization computed, with the sparsity
    pattern it was computed on, for the next factorization of a matrix whose pattern lies within it: K_mm
    after K_mm - sigma M_mm, another prestress case of the same model, a lower shift. The ordering is the
    larger part of the symbolic analysis: at 19k DOF PARDISO's phase 1 takes 0.59 s with METIS and 0.15 s
    with the permutation given, of a 1.2 s factorization; the factor is the same (same fill, same solves
    to round-off)."""

    backend: str
    perm: np.ndarray            # in the backend's own convention (PARDISO: 1-based)
    pattern: sp.csr_matrix      # boolean: the entries the ordering was computed for

    def covers(self, backend: str, pattern: sp.csr_matrix) -> bool:
        """Whether this ordering serves a matrix of ``pattern`` on ``backend``: the same backend and size,
        and no entry outside the pattern it was computed for (more entries would fill more)."""
        if backend != self.backend or pattern.shape != self.pattern.shape:
            return False
        return (self.pattern + pattern).nnz == self.pattern.nnz


def _pattern(indptr: np.ndarray, indices: np.ndarray, n: int) -> sp.csr_matrix:
    return sp.csr_matrix((np.ones(indices.size, dtype=bool), indices, indptr), shape=(n, n))


class Factor(Protocol):
    backend: str
    n_negative: int | None     # number of negative pivots (inertia) when the backend reports it
    fill_ordering: FillOrdering | None     # the ordering a later factorization may reuse

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray: ...


def pardiso_available() -> bool:
    try:
        _mkl_pardiso()
        return True
    except (ImportError, OSError):  # no pypardiso or no MKL runtime
        return False


def available_backends() -> list[str]:
    return (["pardiso"] if pardiso_available() else []) + ["superlu", "dense"]


_MKL: dict = {}


def _load_mkl_rt() -> ctypes.CDLL:
    """MKL's runtime library: next to the interpreter (the mkl wheel), else pypardiso's (slow) search."""
    for path in sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len):
        try:
            return ctypes.CDLL(path)
        except OSError:
            continue
    import pypardiso  # optional dependency, extra "fast"; its import searches sys.prefix (about 1 s)
    return pypardiso.PyPardisoSolver().libmkl


def _mkl_pardiso():
    if "fn" not in _MKL:
        if "error" in _MKL:
            raise _MKL["error"]
        try:
            if importlib.util.find_spec("pypardiso") is None:   # the extra that brings MKL
                raise ImportError("pypardiso is not installed (it is a default dependency on x86-64 Linux and Windows)")
            fn = _load_mkl_rt().pardiso
        except (ImportError, OSError) as exc:
            _MKL["error"] = exc
            raise
        i32p = ctypes.POINTER(ctypes.c_int32)
        fn.argtypes = [ctypes.POINTER(ctypes.c_int64), i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p,
                       i32p, i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p, ctypes.c_void_p, i32p]
        fn.restype = None
        _MKL["fn"] = fn
    return _MKL["fn"]


# factors of one sparsity pattern a PARDISO handle may hold at once (its maxfct): the shifted m-block and K_mm
PARDISO_FACTORS = 2


class PardisoFactor:
    """PARDISO LDL' (mtype -2, real symmetric indefinite; 6, complex symmetric) or LU (11 real, 13 complex)
    of a sparse matrix.

    The CSR arrays are converted once; each solve is one pass over the factor (phase 33), unlike
    pypardiso's own wrapper, which re-checks and re-converts the matrix on every solve.

    ``share``: a real symmetric factor whose matrix has exactly this one's pattern (K_mm and K_mm - sigma
    M_mm where the mass's pattern lies within the stiffness's): this one becomes the second numeric factor
    of its handle (mnum 2), on its symbolic analysis (ordering and symbolic factorization, phase 11, which
    at 20k DOF takes as long as the numeric factorization even with the ordering given). It keeps ``share``
    alive; ``symbolic_shared`` says whether it could.
    """

    backend = "pardiso"

    def __init__(self, A: sp.spmatrix, symmetric: bool, allow_perturbed: bool = False,
                 reuse: FillOrdering | None = None, share: "PardisoFactor | None" = None,
                 diagonal_pivots: bool = False):
        self._fn = _mkl_pardiso()
        self.dtype = np.complex128 if np.iscomplexobj(A.data if sp.issparse(A) else A) else np.float64
        A = sp.csr_matrix(A, dtype=self.dtype)
        if symmetric:
            A = sp.triu(A, format="csr")
            with warnings.catch_warnings():      # PARDISO needs every diagonal entry stored, zeros too
                warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
                A.setdiag(A.diagonal())
        A.sort_indices()
        self.n = A.shape[0]
        if self.dtype == np.complex128:
            self.mtype = 6 if symmetric else 13        # complex symmetric (not Hermitian) / nonsymmetric
        else:
            self.mtype = -2 if symmetric else 11
        self._data = np.ascontiguousarray(A.data)
        self._ia = (A.indptr + 1).astype(np.int32)
        self._ja = (A.indices + 1).astype(np.int32)
        self._mnum, self._owner, self._sibling = 1, None, None
        self._diagonal_pivots, self._d_inv_sqrt = False, None
        placed = None if share is None else share._values_on_pattern(self)
        self.symbolic_shared = placed is not None
        if self.symbolic_shared:
            self._data, self._ia, self._ja = placed, share._ia, share._ja
            self._factorize_on(share, allow_perturbed)
            return
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        self._iparm[0] = 1      # supply iparm
        self._iparm[1] = 2      # METIS nested dissection ordering
        self._iparm[7] = 0      # no iterative refinement: each solve is one pass over the factor
        self._iparm[9] = 13     # pivot perturbation 1e-13 (refused unless allow_perturbed)
        self._iparm[10] = 0 if self.mtype == -2 else 1   # scaling and weighted matching, except for the
        self._iparm[12] = 0 if self.mtype == -2 else 1   # real symmetric case (K - sigma M, K_ii, a Sturm count)
        # 1 x 1 pivots only (iparm(21) = 0, no Bunch-Kaufman 2 x 2 blocks): D is diagonal, which the split
        # solves need; stable for the positive definite matrices they are asked for (a negative pivot shows)
        self._diagonal_pivots = diagonal_pivots and self.mtype == -2
        if self._diagonal_pivots:
            self._iparm[20] = 0
        self._iparm[17] = -1    # report nnz(factor)
        # a real symmetric matrix keeps its METIS ordering (iparm(5) = 2: returned in perm) for the next
        # factorization of a pattern within this one, or takes the one given (iparm(5) = 1)
        pattern = _pattern(A.indptr, A.indices, self.n) if self.mtype == -2 else None
        self.ordering_reused = reuse is not None and pattern is not None and reuse.covers(self.backend, pattern)
        if self.ordering_reused:
            self._iparm[4], self._perm = 1, reuse.perm
        elif pattern is not None:
            self._iparm[4], self._perm = 2, np.zeros(self.n, dtype=np.int32)
        else:
            self._perm = np.zeros(0, dtype=np.int32)
        weakref.finalize(self, PardisoFactor._release, self._fn, self._pt, self.mtype)
        dummy = np.zeros((self.n, 1), dtype=self.dtype)
        self._call(11, dummy)                    # ordering and symbolic factorization
        self.fill_ordering = reuse if self.ordering_reused else (
            None if pattern is None else FillOrdering(self.backend, self._perm.copy(), pattern))
        # peak memory of the factorization in KB: max(iparm(15), iparm(16) + iparm(17))
        check_memory(1024 * max(int(self._iparm[14]), int(self._iparm[15]) + int(self._iparm[16])),
                     f"the PARDISO factor of a {self.n} x {self.n} sparse matrix")
        self._numeric(allow_perturbed)

    def _numeric(self, allow_perturbed: bool) -> None:
        """Phase 22, the numeric factorization, and what it reports (inertia, perturbed pivots, fill); the
        control parameters it ran with are kept for a second factor on the same handle (a solve may change
        some of them afterwards, e.g. iparm(12) for a transposed solve)."""
        self._iparm_factored = self._iparm.copy()
        self._call(22, np.zeros((self.n, 1), dtype=self.dtype))
        self.n_negative = int(self._iparm[22]) if self.mtype == -2 else None
        self.n_perturbed = int(self._iparm[13])
        self.factor_nnz = int(self._iparm[17])
        if self.n_perturbed and not allow_perturbed:
            raise SolverError(f"PARDISO perturbed {self.n_perturbed} pivots: the matrix is singular or nearly so")
        self._d_inv_sqrt = None
        if self._diagonal_pivots and self.n_negative == 0:
            d_inv = self._call(332, np.ones(self.n))      # D^-1 1: the pivots' inverses, in the factor's order
            if np.all(d_inv > 0):
                self._d_inv_sqrt = np.sqrt(d_inv)

    def _values_on_pattern(self, other: "PardisoFactor") -> np.ndarray | None:
        """``other``'s values (not yet factorized) placed on this factor's pattern, explicit zeros where it has
        no entry, when it can be this handle's second numeric factor: real symmetric, its pattern within
        this one's (which fills no more), and the second slot free; else None."""
        free = self._mnum == 1 and (self._sibling is None or self._sibling() is None)
        if not (free and self.mtype == -2 and other.mtype == -2 and other.n == self.n):
            return None
        if np.array_equal(other._ia, self._ia) and np.array_equal(other._ja, self._ja):
            return other._data
        keys = _entry_keys(self._ia, self._ja, self.n)        # row-major: sorted, as the CSR is
        wanted = _entry_keys(other._ia, other._ja, self.n)
        pos = np.searchsorted(keys, wanted)
        if np.any(pos >= keys.size) or np.any(keys[np.minimum(pos, keys.size - 1)] != wanted):
            return None
        data = np.zeros(keys.size, dtype=self.dtype)
        data[pos] = other._data
        return data

    def _factorize_on(self, owner: "PardisoFactor", allow_perturbed: bool) -> None:
        """The numeric factorization as ``owner``'s second factor (mnum 2), on its symbolic analysis."""
        self._pt, self._perm, self._iparm = owner._pt, owner._perm, owner._iparm_factored.copy()
        self._mnum, self._owner = 2, owner
        owner._sibling = weakref.ref(self)
        self.ordering_reused = True
        self.fill_ordering = owner.fill_ordering
        check_memory(1024 * (int(self._iparm[15]) + int(self._iparm[16])),
                     f"a second PARDISO factor of a {self.n} x {self.n} sparse matrix")
        weakref.finalize(self, PardisoFactor._release, self._fn, self._pt, self.mtype, 0, 2, owner)
        self._numeric(allow_perturbed)

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        b = np.asfortranarray(b, dtype=self.dtype)
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        i32 = ctypes.c_int32
        nrhs = 1 if b.ndim == 1 else b.shape[1]
        self._fn(self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(i32(PARDISO_FACTORS)),
                 ctypes.byref(i32(self._mnum)), ctypes.byref(i32(self.mtype)), ctypes.byref(i32(phase)),
                 ctypes.byref(i32(self.n)), self._data.ctypes.data,
                 self._ia.ctypes.data_as(ctypes.POINTER(i32)), self._ja.ctypes.data_as(ctypes.POINTER(i32)),
                 self._perm.ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(nrhs)),
                 self._iparm.ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(0)),
                 b.ctypes.data, x.ctypes.data, ctypes.byref(err))
        if err.value != 0:
            raise SolverError(f"PARDISO error {err.value} in phase {phase} "
                              "(-4: zero pivot, the matrix is singular; -2: out of memory)")
        return x

    @property
    def split_solves(self) -> bool:
        """Whether :meth:`forward` and :meth:`backward` are available: an LDL' of a positive definite matrix
        with 1 x 1 pivots (``diagonal_pivots``), A = P L D L' P' = (P L D^1/2)(P L D^1/2)'."""
        return self._d_inv_sqrt is not None

    def _split_phase(self, phase: int, v: np.ndarray) -> np.ndarray:
        """One of the split phases (331 forward, 333 backward) on a vector or on each column of a block: with
        more than one right-hand side they returned wrong columns after the first (MKL 2026.2, LDL')."""
        v = np.asarray(v, dtype=float)
        if v.ndim == 1:
            return self._call(phase, v)
        return np.column_stack([self._call(phase, np.ascontiguousarray(v[:, j])) for j in range(v.shape[1])]) \
            if v.shape[1] else np.zeros_like(v)

    def _scaled(self, v: np.ndarray) -> np.ndarray:
        return self._d_inv_sqrt * v if v.ndim == 1 else self._d_inv_sqrt[:, None] * v

    def forward(self, b: np.ndarray) -> np.ndarray:
        """y = D^-1/2 L^-1 P' b, the forward half of a solve (phase 331, then the pivots' scaling)."""
        return np.ascontiguousarray(self._scaled(self._split_phase(331, b)))

    def backward(self, y: np.ndarray) -> np.ndarray:
        """x = P L^-T D^-1/2 y, the backward half (phase 333): backward(forward(b)) = A^-1 b."""
        return np.ascontiguousarray(self._split_phase(333, self._scaled(np.asarray(y, dtype=float))))

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        """A^-1 b, or A^-T b with ``transpose`` (the same factor: iparm(12) = 2)."""
        if not transpose or self.mtype in (-2, 6):
            return np.ascontiguousarray(self._call(33, b))
        self._iparm[11] = 2
        try:
            return np.ascontiguousarray(self._call(33, b))
        finally:
            self._iparm[11] = 0

    @staticmethod
    def _release(fn, pt, mtype, phase: int = -1, mnum: int = 1, owner=None):
        """Free the handle's memory (phase -1, every factor) or one numeric factor (phase 0, ``mnum``);
        ``owner`` is only held, so that a second factor's handle outlives it."""
        err = ctypes.c_int32(0)
        i32 = ctypes.c_int32
        dummy = np.zeros(1)
        idx = np.ones(2, dtype=np.int32)
        fn(pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(i32(PARDISO_FACTORS)),
           ctypes.byref(i32(mnum)), ctypes.byref(i32(mtype)), ctypes.byref(i32(phase)), ctypes.byref(i32(1)),
           dummy.ctypes.data,
           idx.ctypes.data_as(ctypes.POINTER(i32)), idx.ctypes.data_as(ctypes.POINTER(i32)),
           idx.ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(1)),
           np.zeros(64, dtype=np.int32).ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(0)),
           dummy.ctypes.data, dummy.ctypes.data, ctypes.byref(err))


def _entry_keys(ia: np.ndarray, ja: np.ndarray, n: int) -> np.ndarray:
    """row * n + column of each entry of a 1-based CSR pattern (int64, increasing for sorted rows)."""
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(ia))
    return rows * n + (ja.astype(np.int64) - 1)


def nested_dissection(A: sp.spmatrix) -> np.ndarray | None:
    """A METIS nested-dissection ordering of the graph of A (pymetis), or None where pymetis is missing."""
    try:
        import pymetis
    except ImportError:
        return None
    G = sp.csr_matrix(A, copy=True)
    G = (abs(G) + abs(G).T).tocsr()
    G.setdiag(0)
    G.eliminate_zeros()
    G.sort_indices()
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(G.indptr.astype(np.int64), G.indices.astype(np.int64)))
    return np.asarray(perm, dtype=np.int64)


SUPERLU_ORDERINGS = {"mmd": "MMD_AT_PLUS_A", "colamd": "COLAMD", "metis": "NATURAL"}
# threshold partial pivoting of a general or complex matrix (scaled to a unit diagonal): a diagonal pivot
# is kept while at least this fraction of its column's largest entry
PIVOT_THRESHOLD = 0.1


class SuperLUFactor:
    """scipy SuperLU. Symmetric matrices: symmetric mode (diagonal pivots), where P A P' = L U with
    U = D L', so the signs of diag(U) give the inertia. ``ordering``: "metis" (nested dissection of
    METIS through pymetis on the graph of |A| + |A'|, applied as P A P' before a natural-order
    factorization: the ordering of PARDISO, the least fill on 3D meshes), "mmd" (SuperLU's MMD on A' + A)
    or "colamd" (scipy's default); "auto" is METIS where pymetis is installed, else MMD for a symmetric
    matrix and COLAMD for a general one.

    A general matrix with METIS is scaled symmetrically, S A S with S = |diag(A)|^-1/2 (1 where the
    diagonal is zero), and factorized in SuperLU's symmetric mode with threshold partial pivoting
    (``diag_pivot_thresh`` PIVOT_THRESHOLD: a diagonal pivot is kept unless it is smaller than that fraction
    of its column's largest entry, then the row is exchanged); solves are x = S (S A S)^-1 S b, and the
    same with A'. The scaling makes a stiffness matrix's diagonal 1 and its off-diagonal entries at most
    about 1 in magnitude, whatever the units of its DOF (rotations beside translations), so that the
    diagonal pivots stand. The ERD systems of follower cases are nonsymmetric in value only (K^cor, about
    1e-4 of K), and their nested-dissection factor has the fill of the symmetric one, where COLAMD's column
    ordering fills about 2.8x as much (20k-DOF hex block: 14.1 M against 40.3 M entries, 0.5 s against
    4.2 s). A complex matrix (the dynamic stiffness K (1 + i g) - w^2 M + i w C of a direct frequency
    response) is factorized in complex arithmetic, in that way whether it is symmetric or not: near a
    resonance it is indefinite and needs the pivoting."""

    backend = "superlu"

    def __init__(self, A: sp.spmatrix, symmetric: bool, ordering: str = "auto",
                 reuse: FillOrdering | None = None):
        self.dtype = np.complex128 if np.iscomplexobj(A.data if sp.issparse(A) else A) else np.float64
        A = sp.csc_matrix(A, dtype=self.dtype)
        pivoted = not symmetric or self.dtype == np.complex128      # threshold pivoting, not diagonal pivots
        self._perm, self._scale = None, None
        self.fill_ordering, self.ordering_reused = None, False
        if ordering == "auto":
            ordering = "metis" if importlib.util.find_spec("pymetis") else ("mmd" if symmetric else "colamd")
        if ordering == "metis":
            A.sort_indices()
            pattern = _pattern(A.indptr, A.indices, A.shape[0])     # of A' (CSC read as CSR)
            if not symmetric:                                       # the graph METIS orders: A + A'
                pattern = (pattern + pattern.T).tocsr()
                pattern.sort_indices()
            self.ordering_reused = reuse is not None and reuse.covers(self.backend, pattern)
            self._perm = reuse.perm if self.ordering_reused else nested_dissection(A)
            if self._perm is None:
                ordering = "mmd" if symmetric else "colamd"
            else:
                self.fill_ordering = reuse if self.ordering_reused else \
                    FillOrdering(self.backend, self._perm, pattern)
                if pivoted:
                    self._scale = _diagonal_scaling(A)
                    S = sp.diags(self._scale)
                    A = (S @ A @ S).tocsc()
                A = A[self._perm][:, self._perm].tocsc()
        self.ordering = ordering
        try:
            entry = np.dtype(self.dtype).itemsize + 4                # a value and its row index
            check_memory(SUPERLU_FILL_GUESS * entry * A.nnz, f"the SuperLU factor of a {A.shape[0]} x "
                         f"{A.shape[1]} sparse matrix with {A.nnz} entries (a guess of its fill)")
            if not pivoted:
                self._lu = spla.splu(A, permc_spec=SUPERLU_ORDERINGS[ordering], diag_pivot_thresh=0.0,
                                     options={"SymmetricMode": True})
            elif ordering == "metis":
                self._lu = spla.splu(A, permc_spec="NATURAL", diag_pivot_thresh=PIVOT_THRESHOLD,
                                     options={"SymmetricMode": True})
            else:
                self._lu = spla.splu(A, permc_spec=SUPERLU_ORDERINGS[ordering])
        except RuntimeError as exc:
            raise SolverError(f"SuperLU: {exc} (the matrix is singular)") from None
        except MemoryError:
            raise SolverError(f"the SuperLU factor of a {A.shape[0]} x {A.shape[1]} sparse matrix does not fit "
                              f"in memory ({available_memory() / 2**30:.1f} GiB available)") from None
        self.factor_nnz = int(self._lu.nnz)
        # in symmetric mode (the natural or MMD order of A' + A kept for rows and columns): the pivots
        # threshold pivoting took off the diagonal; None where the rows are ordered by pivoting anyway (COLAMD)
        symmetric_mode = not pivoted or ordering == "metis"
        self.row_exchanges = int(np.count_nonzero(self._lu.perm_r != self._lu.perm_c)) if symmetric_mode else None
        self.n_negative = None
        if not pivoted and self._lu.nnz <= SUPERLU_INERTIA_MAX_NNZ and self.row_exchanges == 0:
            d = self._lu.U.diagonal()
            self.n_negative = int(np.count_nonzero(d < 0))

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        b = np.asarray(b)
        if np.iscomplexobj(b) and self.dtype == np.float64:     # a real factor: the two parts apart
            return self.solve(b.real, transpose) + 1j * self.solve(b.imag, transpose)
        b = np.asarray(b, dtype=self.dtype)
        trans = "T" if transpose else "N"
        if self._scale is not None:                  # x = S (S A S)^-1 S b, and the same with A'
            b = b * self._scale.reshape((-1,) + (1,) * (b.ndim - 1))
        if self._perm is None:
            x = self._lu.solve(b, trans=trans)
        else:
            x = np.empty_like(b)
            x[self._perm] = self._lu.solve(b[self._perm], trans=trans)
        if self._scale is not None:
            x *= self._scale.reshape((-1,) + (1,) * (x.ndim - 1))
        return x


def _diagonal_scaling(A: sp.spmatrix) -> np.ndarray:
    """S = |diag(A)|^-1/2, 1 where the diagonal is zero (a Lagrange row, a massless DOF at w = 0)."""
    d = np.abs(A.diagonal())
    with np.errstate(divide="ignore"):
        return np.where(d > 0, 1.0 / np.sqrt(d), 1.0)


class DenseFactor:
    """LAPACK LDL'-free path for small matrices: Cholesky when positive definite, else LU."""

    backend = "dense"

    fill_ordering = None
    ordering_reused = False

    def __init__(self, A: np.ndarray, symmetric: bool):
        check_memory(8 * 2 * np.size(A), f"a dense {np.shape(A)[0]} x {np.shape(A)[1]} factorization")
        A = np.asarray(A, dtype=float)
        self.factor_nnz = A.size
        self._chol = None
        if symmetric:
            try:
                self._chol = la.cho_factor(A, lower=True, check_finite=False)
                self.n_negative = 0
                return
            except la.LinAlgError:
                w = la.eigvalsh(A)
                self.n_negative = int(np.count_nonzero(w < 0))
        else:
            self.n_negative = None
        self._lu = la.lu_factor(A, check_finite=False)
        if np.any(np.diag(self._lu[0]) == 0):
            raise SolverError("dense LU: the matrix is singular")

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        if self._chol is not None:
            return la.cho_solve(self._chol, b, check_finite=False)
        return la.lu_solve(self._lu, b, trans=1 if transpose else 0, check_finite=False)


def available_memory() -> int:
    """Bytes of physical memory available now (Linux: MemAvailable; elsewhere the free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def check_memory(needed: int, what: str) -> None:
    """SolverError naming the size when ``needed`` bytes will not fit in the memory available."""
    have = available_memory()
    if needed > have:
        raise SolverError(f"{what} needs about {needed / 2**30:.1f} GiB, more than the {have / 2**30:.1f} GiB of "
                          "memory available: the model is too large for this machine")


def choose_backend(requested="auto"):
    if callable(requested):
        return requested
    if requested == "auto":
        return "pardiso" if pardiso_available() else "superlu"
    if requested == "pardiso" and not pardiso_available():
        raise SolverError("solver backend 'pardiso' was requested but pypardiso/MKL is not installed "
                          "(a default dependency on x86-64 Linux and Windows; elsewhere SuperLU serves)")
    if requested not in ("pardiso", "superlu", "dense"):
        raise SolverError(f"unknown solver backend {requested!r}; expected auto, pardiso, superlu or dense")
    return requested


def factorize(A, *, symmetric: bool, backend="auto", reuse: FillOrdering | None = None,
              share: Factor | None = None, diagonal_pivots: bool = False) -> Factor:
    """Factorize A once; ``solve`` then costs one pass over the factor per right-hand-side block.
    ``backend``: a name (:func:`choose_backend`) or a callable ``(A, symmetric) -> Factor`` (the benchmarks'
    other candidates). ``reuse``: the fill ordering of an earlier factorization (``factor.fill_ordering``),
    taken when it covers A's pattern (:class:`FillOrdering`), computed anew otherwise. ``share``: a live
    PARDISO factor of a matrix of A's exact pattern, whose symbolic analysis A's factor then shares
    (:class:`PardisoFactor`). ``diagonal_pivots``: a PARDISO LDL' with 1 x 1 pivots, whose split solves
    (``factor.split_solves``) give symmetric forms such as D^-1/2 L^-1 P' M P L^-T D^-1/2."""
    if callable(backend):
        return backend(A, symmetric)
    if not sp.issparse(A):
        return DenseFactor(A, symmetric)
    name = choose_backend(backend)
    if name == "dense":
        return DenseFactor(A.toarray(), symmetric)
    if name == "pardiso":
        return PardisoFactor(A, symmetric, reuse=reuse, share=share if isinstance(share, PardisoFactor) else None,
                             diagonal_pivots=diagonal_pivots)
    return SuperLUFactor(A, symmetric, reuse=reuse)
