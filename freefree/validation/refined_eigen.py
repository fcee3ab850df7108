"""An eigenvalue of a stored pencil to many digits: the reference the double-precision solvers are judged by.

The matrices K and M a job gives are double-precision numbers; each pencil has exact eigenvalues. A
backward-stable solver in double precision finds those of a pencil within about eps ||K|| of the stored
one, which for the lowest elastic modes of a finely meshed structure may move them by up to

    eps lambda_max / lambda_i        (eps = 2.2e-16; lambda_max ~ the stiffest element's k / m)

relative (the low modes live on the cancellation of large element terms in K x). On the 1,000-element
follower beam of benchmarks/nonsymmetric_eigen.py lambda_max / lambda_3 is about 7e12, so that bound is
about 2e-3 and two solvers need not agree to 1e-8; to tell how close each one is, this module computes the
exact eigenvalue by Newton's method on

    F(x, lambda) = [(K - lambda M) x; c' x - 1] = 0

(Dongarra, Moler and Wilkinson's refinement): each correction solves the bordered system

    J [dx; dlambda] = -F,     J = [[K - lambda_k M, -M x_k], [c', 0]]      (c = conj(x_0) / (x_0^H x_0))

with J factorized in double precision (a sparse LU at the iterate rounded to double), while F is evaluated
in ``digits``-digit arithmetic (mpmath) on the stored entries taken exactly, and x and lambda are kept in
it. The iteration converges quadratically until J's own rounding limits each correction to about
kappa(J) eps relative, and linearly at that rate after, so from a start good to a few digits it reaches
the high-precision round-off in a handful of steps; the final relative residual ||(K - lambda M) x|| /
||K x|| says how far it got (about 1e-30 at 40 digits). A simple eigenvalue only (J is singular at a
multiple one); complex ones (flutter) in complex arithmetic.

Example: the pencil diag(1, 3), identity, started near 3:

>>> import numpy as np
>>> r = refined_eigenpair(np.diag([1.0, 3.0]), np.eye(2), 2.9, np.array([0.1, 1.0]))
>>> float(abs(r.eigenvalue - 3)) < 1e-30, r.residual < 1e-30
(True, True)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError


@dataclass
class RefinedPair:
    """The refined eigenvalue (an mpmath number: ``float()`` / ``complex()`` of it for double), the final
    relative residual ||(K - lambda M) x||_inf / ||K x||_inf (in the high precision) and the Newton steps."""

    eigenvalue: object
    residual: float
    steps: int


def _bordered(K: sp.csr_matrix, M: sp.csr_matrix, lam, x: np.ndarray, c: np.ndarray):
    """The sparse LU of Newton's matrix J = [[K - lambda M, -M x], [c', 0]] at the current iterate (double)."""
    J = sp.bmat([[K - lam * M, sp.csr_matrix(-(M @ x)[:, None])], [sp.csr_matrix(c[None, :]), None]],
                format="csc").astype(x.dtype)
    try:
        return spla.splu(J)
    except RuntimeError as exc:
        raise SolverError(f"refined_eigenpair: Newton's bordered matrix is singular ({exc}): a multiple "
                          "eigenvalue, or a start too far off") from None


class _HighPrecisionMatrix:
    """The rows of a sparse matrix with its entries as exact mpmath numbers, for A x in high precision."""

    def __init__(self, A: sp.csr_matrix, mp):
        self._mp = mp
        convert = mp.mpc if np.iscomplexobj(A.data) else mp.mpf
        self._rows = [([convert(v) for v in A.data[A.indptr[i]:A.indptr[i + 1]]],
                       A.indices[A.indptr[i]:A.indptr[i + 1]].tolist()) for i in range(A.shape[0])]

    def matvec(self, x: list) -> list:
        return [self._mp.fdot(d, [x[j] for j in cols]) for d, cols in self._rows]


def refined_eigenpair(K, M, lam0: complex, x0: np.ndarray, *, digits: int = 40, tol: float | None = None,
                      max_steps: int = 30) -> RefinedPair:
    """The eigenvalue of (K, M) near a start (lam0, x0) good to a few digits, refined to ``digits``
    digits (see the module docstring) until the relative residual is at most ``tol`` (default
    10^(10 - digits), above that arithmetic's round-off). K, M: dense or sparse, square; a start whose
    iteration does not converge (a multiple eigenvalue, a start too far off) raises SolverError."""
    import mpmath                       # pure Python; a test dependency (pyproject's "test" extra)
    mp = mpmath.MPContext()             # a context of its own: the caller's mpmath precision is left alone
    mp.dps = digits
    tol = 10.0 ** (10 - digits) if tol is None else tol
    K, M = sp.csr_matrix(K), sp.csr_matrix(M)
    x0 = np.asarray(x0)
    complex_ = np.iscomplexobj(x0) or np.iscomplexobj(lam0) or np.iscomplexobj(K.data) or np.iscomplexobj(M.data)
    dtype = complex if complex_ else float
    x0 = (x0 / x0[np.argmax(np.abs(x0))]).astype(dtype)
    c = np.conj(x0) / np.vdot(x0, x0).real
    num = mp.mpc if complex_ else mp.mpf
    Kh, Mh = _HighPrecisionMatrix(K, mp), _HighPrecisionMatrix(M, mp)
    x, lam, ch = [num(v) for v in x0], num(dtype(lam0)), [num(v) for v in c]
    to_double = complex if complex_ else float
    last = np.inf
    for step in range(1, max_steps + 1):
        Kx, Mx = Kh.matvec(x), Mh.matvec(x)
        F = [a - lam * b for a, b in zip(Kx, Mx)] + [mp.fdot(ch, x) - 1]
        residual = float(max(abs(v) for v in F[:-1]) / max(max(abs(v) for v in Kx), mp.mpf(10) ** -digits))
        if residual <= tol:
            return RefinedPair(lam, residual, step - 1)
        if residual > 0.5 * last:
            raise SolverError(f"refined_eigenpair: the Newton iteration does not contract (residual "
                              f"{residual:.1e} after {step - 1} steps): a multiple eigenvalue, or a start too "
                              "far off")
        last = residual
        d = _bordered(K, M, to_double(lam), np.array([to_double(v) for v in x], dtype=dtype), c).solve(
            -np.array([to_double(v) for v in F], dtype=dtype))
        x = [xi + num(di) for xi, di in zip(x, d[:-1])]
        lam = lam + num(d[-1])
    raise SolverError(f"refined_eigenpair: not converged to {tol:.0e} in {max_steps} steps (residual {last:.1e})")
