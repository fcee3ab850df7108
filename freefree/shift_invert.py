"""The shift-invert operator of a bordered ERD matrix: (K - sigma M)^-1 applied to vectors and blocks, the seam
between the eigen solvers (:mod:`freefree.eigen`, :mod:`freefree.krylov`) and the factorization
(:mod:`freefree.factor`).

The ERD system has R dense rows/columns around the sparse m-block. With
A = K - sigma M = [[A_rr, A_rm], [A_mr, A_mm]], only A_mm is factorized, and

    Z = A_mm^-1 A_mr,   S = A_rr - A_rm Z                         (R x R Schur complement)
    x_r = S^-1 (b_r - A_rm A_mm^-1 b_m),   x_m = A_mm^-1 b_m - Z x_r

so every application of C = A^-1 M costs one pass over the factor of A_mm, for a block of vectors at once,
and inertia(A) = inertia(A_mm) + inertia(S) (the Sturm count of the shift). :func:`purified` is one more
pass on a set of Ritz vectors.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .erd import Bordered
from .errors import SolverError
from .factor import FillOrdering, factorize


class BorderedShiftInvert:
    """(K - sigma M)^-1 for a bordered ERD matrix, factorizing only A_mm (see module docstring); with
    ``symmetric=False`` an LU of the nonsymmetric A_mm, whose transposed solves give A^-T as well:

        A' = [[A_rr', A_mr'], [A_rm', A_mm']],   Z_t = A_mm^-T A_rm',   S_t = A_rr' - A_mr' Z_t = S'

    ``at_eigenvalue``: sigma is (close to) an eigenvalue on purpose (the chord matrix of
    :mod:`freefree.refinement`), so S is inverted however ill-conditioned, refused only when exactly
    singular; otherwise a numerically singular S is refused (the solvers move the shift).
    """

    def __init__(self, K: Bordered, M: Bordered, sigma: float, backend: str, _reuse=None,
                 symmetric: bool = True, ordering: FillOrdering | None = None, at_eigenvalue: bool = False):
        self.sigma = sigma
        self.symmetric = symmetric
        self.A_rm = K.rm - sigma * M.rm
        self.A_mr = K.mr - sigma * M.mr
        self.R = K.n_r
        t0 = time.perf_counter()
        if _reuse is None:
            self.factor = factorize(sp.csr_matrix(K.mm - sigma * M.mm), symmetric=symmetric, backend=backend,
                                    reuse=ordering)
            self.Z = np.asarray(self.factor.solve(self.A_mr)).reshape(self.A_mr.shape)
        else:
            self.factor, self.Z, _ = _reuse
        self.factor_seconds = time.perf_counter() - t0 if _reuse is None else _reuse[2]
        S = (K.rr - sigma * M.rr) - self.A_rm @ self.Z
        self.S = 0.5 * (S + S.T) if symmetric else S
        self.n_negative = None
        if symmetric:
            w = np.linalg.eigvalsh(self.S)
            if self.factor.n_negative is not None:
                self.n_negative = self.factor.n_negative + int(np.count_nonzero(w < 0))
            singular = np.min(np.abs(w), initial=np.inf) == 0
        else:
            singular = self.R and np.linalg.matrix_rank(self.S) < self.R
        if singular and not at_eigenvalue:
            raise SolverError("K - sigma M is singular at the shift")
        try:
            self.S_inv = np.linalg.inv(self.S)
        except np.linalg.LinAlgError:
            raise SolverError("K - sigma M is singular at the shift") from None
        self._Z_t = None
        self.n_solves = 0           # right-hand sides solved (vectors, not blocks)
        self.n_passes = 0           # passes over the factor (one per block of right-hand sides)
        self.solve_seconds = 0.0    # time in those passes

    def with_rr(self, K: Bordered, M: Bordered) -> "BorderedShiftInvert":
        """The operator of a matrix that differs only in K_rr (control): same factor of A_mm and same
        Z = A_mm^-1 A_mr; only the R x R Schur complement is new."""
        return BorderedShiftInvert(K, M, self.sigma, self.factor.backend,
                                   _reuse=(self.factor, self.Z, self.factor_seconds), symmetric=self.symmetric)

    def solve_mm(self, b: np.ndarray) -> np.ndarray:
        """(K_mm - sigma M_mm)^-1 b with the stored factor."""
        return np.asarray(self.factor.solve(b)).reshape(b.shape)

    def _count(self, b: np.ndarray) -> None:
        self.n_solves += 1 if b.ndim == 1 else b.shape[1]
        self.n_passes += 1

    def solve(self, b: np.ndarray) -> np.ndarray:
        """A^-1 b for a vector or a block of columns (one pass over the factor; a complex b in one pass
        with its real and imaginary parts side by side)."""
        if np.iscomplexobj(b):
            return _complex_by_parts(self.solve, b)
        self._count(b)
        t0 = time.perf_counter()
        R = self.R
        y_m = np.asarray(self.factor.solve(b[R:])).reshape(b[R:].shape)
        x_r = self.S_inv @ (b[:R] - self.A_rm @ y_m)
        self.solve_seconds += time.perf_counter() - t0
        return np.concatenate([x_r, y_m - self.Z @ x_r])

    def solve_transposed(self, b: np.ndarray) -> np.ndarray:
        """A^-T b with the same factor (left modes of a nonsymmetric pencil)."""
        if self.symmetric:
            return self.solve(b)
        if np.iscomplexobj(b):
            return _complex_by_parts(self.solve_transposed, b)
        if self._Z_t is None:
            A_rm_t = np.ascontiguousarray(self.A_rm.T)
            self._Z_t = np.asarray(self.factor.solve(A_rm_t, transpose=True)).reshape(A_rm_t.shape)
        self._count(b)
        R = self.R
        y_m = np.asarray(self.factor.solve(b[R:], transpose=True)).reshape(b[R:].shape)
        x_r = self.S_inv.T @ (b[:R] - self.A_mr.T @ y_m)
        return np.concatenate([x_r, y_m - self._Z_t @ x_r])


def _complex_by_parts(solve, b: np.ndarray) -> np.ndarray:
    """A real operator on a complex vector or block: [Re b, Im b] in one block, recombined."""
    B = b.reshape(b.shape[0], -1)
    X = solve(np.hstack([B.real, B.imag]))
    s = B.shape[1]
    return (X[:, :s] + 1j * X[:, s:]).reshape(b.shape)


def mass_scaling(M: Bordered) -> np.ndarray:
    """d = sqrt(diag(Mtilde)) (floored at 1e-8 of its largest entry), the diagonal scaling under which the
    Euclidean inner product of the Krylov basis is close to the M-inner product: the operator
    D C D^-1 has the eigenvalues of C and is far less non-normal when the DOF differ in scale
    (translations against rotations), which keeps its Ritz values well conditioned."""
    mm = M.mm.diagonal() if sp.issparse(M.mm) else np.diag(M.mm)
    diag = np.abs(np.concatenate([np.diag(M.rr), np.asarray(mm).ravel()]))
    top = float(diag.max(initial=0.0))
    return np.sqrt(np.maximum(diag, 1e-8 * top if top > 0 else 1.0))


def purified(solve, M: Bordered, X: np.ndarray) -> np.ndarray:
    """X <- C X = (K - sigma M)^-1 M X, one more pass over the factor (Ericsson and Ruhe's purification):
    it damps the round-off the orthogonalizations leave in every direction, which K, the stiffest
    element's scale, would otherwise amplify in the residual K x - lambda M x. Scale is left to the caller."""
    return np.asarray(solve(M.matvec(X)))
