"""Direct solve of the frequency response, equation (1) of :mod:`freefree.frf`, and the complex bordered
solver that the modal residual flexibility of a nonsymmetric system shares.

Direct solve of (1) per frequency, one factorization per frequency. Bordered Schur solve: with
A = [[A_rr, A_rm], [A_mr, A_mm]] only the sparse A_mm is factorized (R <= 6 border columns):

    Z = A_mm^-1 A_mr,   S = A_rr - A_rm Z,   x_r = S^-1 (b_r - A_rm A_mm^-1 b_m),   x_m = A_mm^-1 b_m - Z x_r

followed by iterative refinement on the whole bordered system. A_mm is complex; backends: complex SuperLU
(everywhere; METIS nested dissection and threshold partial pivoting, :class:`freefree.factor.SuperLUFactor`,
the ordering computed at the first frequency and kept for the others, whose pattern is the same), or
PARDISO (MKL, a default dependency on x86-64 Linux and Windows) in complex arithmetic: complex symmetric
LDL' (mtype 6; A = A' without conjugation) when K, M and C are symmetric, complex LU (mtype 13) otherwise.

If A_mm alone is singular (an undamped resonance of the model fixed at the c-set) the full bordered matrix
(scipy.sparse.bmat of the dense border and A_mm) is factorized instead. Each frequency is solved on its own,
so a grid split by :func:`frequency_chunks` and solved in separate processes joins into the identical result.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from ..erd import Bordered
from ..errors import InputError, SolverError
from ..factor import FillOrdering, SuperLUFactor, choose_backend, factorize
from .damping import _clean, structural_damping
from .grid import TWO_PI, _finite_number
from .outputs import Recovery


def _bordered_full(A: Bordered) -> sp.csc_matrix:
    return sp.bmat([[sp.csr_matrix(A.rr), sp.csr_matrix(A.rm)], [sp.csr_matrix(A.mr), sp.csr_matrix(A.mm)]],
                   format="csc")


class _ComplexFactor:
    """A complex sparse factorization: PARDISO complex symmetric (mtype 6) or nonsymmetric (13), or SuperLU
    (complex, METIS ordering, threshold pivoting), which takes the fill ordering ``reuse`` of an earlier
    frequency where it covers A's pattern."""

    def __init__(self, A: sp.spmatrix, symmetric: bool, backend: str, reuse: FillOrdering | None = None):
        self.backend = backend
        self.n = A.shape[0]
        if backend == "pardiso":
            self._f = factorize(sp.csr_matrix(A, dtype=complex), symmetric=symmetric, backend="pardiso")
        else:
            self._f = SuperLUFactor(sp.csc_matrix(A, dtype=complex), symmetric, reuse=reuse)
        self.fill_ordering = self._f.fill_ordering

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=complex)
        return np.asarray(self._f.solve(b)).reshape(b.shape)


class _BorderedComplexSolve:
    """(A)^-1 for a complex bordered A: factor of A_mm + R x R Schur complement (see module docstring);
    the full bordered matrix is factorized when A_mm alone is singular."""

    def __init__(self, A: Bordered, symmetric: bool, backend: str, full: bool = False,
                 reuse: FillOrdering | None = None):
        self.A = A
        self.R = A.n_r
        self.full = None
        self.fill_ordering = reuse
        if full:
            self.full = _ComplexFactor(_bordered_full(A), symmetric, backend)
            return
        try:
            self.f = _ComplexFactor(A.mm, symmetric, backend, reuse=reuse)
            self.fill_ordering = self.f.fill_ordering
            Z = self.f.solve(np.asarray(A.mr))
            S = A.rr - A.rm @ Z
            if not np.all(np.isfinite(Z)) or np.linalg.cond(S) > 1e14:
                raise SolverError("singular Schur complement")
            self.Z, self.S_lu = Z, la.lu_factor(S)
        except (SolverError, la.LinAlgError, ValueError):
            self.full = _ComplexFactor(_bordered_full(A), symmetric, backend)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.full is not None:
            return self.full.solve(b)
        R = self.R
        y = self.f.solve(b[R:])
        xr = la.lu_solve(self.S_lu, b[:R] - self.A.rm @ y)
        return np.concatenate([xr, y - self.Z @ xr])


def _solve_refined(solver, A: Bordered, b: np.ndarray, steps: int, rtol: float) -> tuple[np.ndarray, float]:
    x = solver.solve(b)
    bn = max(float(np.linalg.norm(b)), np.finfo(float).tiny)
    r = b - A.matvec(x)
    res = float(np.linalg.norm(r)) / bn
    for _ in range(steps):
        if res <= rtol:
            break
        x = x + solver.solve(r)
        r = b - A.matvec(x)
        res = float(np.linalg.norm(r)) / bn
    return x, res


def direct_frf(K: Bordered, M: Bordered, F: np.ndarray, freqs_hz: np.ndarray, *, C: Bordered | None = None,
               structural_g: float = 0.0, zeta_equivalent: float | None = None, recovery_matrix=None,
               backend: str = "auto", refinement_steps: int = 2, info: dict | None = None) -> np.ndarray:
    """Direct solve of (K (1 + i g) - w^2 M + i w C) q = Ftilde, one factorization per frequency.

    ``zeta_equivalent``: modal-like damping as structural damping g = 2 zeta (equal at resonance), added to
    ``structural_g``. ``recovery_matrix`` S (n_s x (R+M)): return S q (n_s x n_freq) instead of q, so only the
    output rows are kept. Sparse m-block: bordered Schur solve with ``backend`` "superlu" (complex SuperLU),
    "pardiso" (complex PARDISO; needs pypardiso) or "auto" (PARDISO if installed); dense: LAPACK LU.
    Iterative refinement on the bordered system; the largest relative residual goes to ``info``."""
    g = structural_damping(structural_g)
    if zeta_equivalent is not None:
        ze = _finite_number(zeta_equivalent, "frf.damping.modal")
        if ze < 0:
            raise InputError(f"frf.damping.modal: the damping ratio must be >= 0, got {ze}")
        g += 2.0 * ze
    K, M, C = _clean(K), _clean(M), _clean(C)
    F = np.asarray(F, dtype=complex)
    n = K.shape[0]
    if F.shape[0] != n:
        raise InputError(f"frf.excitation: load vector has {F.shape[0]} rows, the ERD system {n}")
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    S = None if recovery_matrix is None else sp.csr_matrix(recovery_matrix)
    out = np.empty(((n if S is None else S.shape[0]),) + F.shape[1:] + (f.size,), dtype=complex)
    sparse = K.is_sparse or M.is_sparse or (C is not None and C.is_sparse)
    symmetric = max(K.asymmetry(), M.asymmetry(), 0.0 if C is None else C.asymmetry()) <= 1e-12
    name = "dense"
    if sparse:
        name = choose_backend(backend)
        if name == "dense":
            sparse = False
    worst = 0.0
    ordering: FillOrdering | None = None      # A_mm's pattern is the same at every frequency
    Kc = K * (1.0 + 1j * g)
    for j, fj in enumerate(f):
        w = TWO_PI * fj
        A = Kc + M * (-w * w)
        if C is not None:
            A = A + C * (1j * w)
        A = _clean(A)
        try:
            if sparse:
                A = Bordered(A.rr, A.rm, A.mr, sp.csr_matrix(A.mm))
                solver = _BorderedComplexSolve(A, symmetric, name, reuse=ordering)
                ordering = solver.fill_ordering
            else:
                lu = la.lu_factor(A.to_dense(), check_finite=False)
                if np.any(np.diag(lu[0]) == 0):
                    raise SolverError("dense LU: the matrix is singular")
                solver = _DenseSolve(lu)
            q, res = _solve_refined(solver, A, F, refinement_steps, 1e-12)
            if res > 1e-8 and sparse and solver.full is None:     # A_mm (nearly) singular: whole matrix
                solver = _BorderedComplexSolve(A, symmetric, name, full=True)
                q, res = _solve_refined(solver, A, F, refinement_steps, 1e-12)
        except SolverError as exc:
            raise InputError(f"frf.frequencies: the dynamic stiffness is singular at {fj:g} Hz ({exc}); "
                             "a free-free model cannot be solved directly at 0 Hz, and an undamped model "
                             "not at a natural frequency") from None
        if not np.all(np.isfinite(q)):
            raise InputError(f"frf.frequencies: the dynamic stiffness is singular at {fj:g} Hz")
        worst = max(worst, res)
        out[..., j] = q if S is None else S @ q
    if info is not None:
        info.update({"method": "direct", "backend": name, "structural_g": g,
                     "max_relative_residual": worst, "factorizations": int(f.size)})
    return out


class _DenseSolve:
    def __init__(self, lu):
        self.lu = lu

    def solve(self, b):
        return la.lu_solve(self.lu, b, check_finite=False)


def direct_response(K: Bordered, M: Bordered, F: np.ndarray, freqs_hz: np.ndarray, rec: Recovery,
                    **kw) -> tuple[list[np.ndarray], dict]:
    """Outputs of the direct solve: per output (n_out x n_freq), and the solver info."""
    info: dict = {}
    Z = direct_frf(K, M, F, freqs_hz, recovery_matrix=rec.S, info=info, **kw)
    return rec.combine(Z, freqs_hz), info
