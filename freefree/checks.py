"""Input checks on model matrices; each failure names the matrix and what was expected."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .errors import InputError

SYMMETRY_TOL = 1e-10        # max |A - A'| / max |A| accepted as symmetric
INPUT_SYMMETRY_TOL = 1e-6   # an input that must be symmetric may differ from it by this much (round-off of
                            # its writer, e.g. single-precision OP4), and is then used as (A + A') / 2
DENSE_PSD_CHECK_MAX = 1000  # full eigenvalue check of the mass up to this size
MUST_BE_SYMMETRIC = ("K, the mass, the damping and a dead-load K^g must be symmetric; only a follower K^g (a "
                     "prestress named 'follower...') and K^cor (follower_correction) may be nonsymmetric")


def is_follower(prestress: str) -> bool:
    """A prestress whose load follows the deformation (a pressure): its K^g and K^cor may be nonsymmetric."""
    return prestress.startswith("follower")


def _max_abs(A) -> float:
    if sp.issparse(A):
        return float(abs(A).max()) if A.nnz else 0.0
    return float(np.max(np.abs(A))) if A.size else 0.0


def check_square(A, name: str, n: int | None = None) -> None:
    shape = getattr(A, "shape", None)
    if shape is None or len(shape) != 2:
        raise InputError(f"{name}: expected a 2-D matrix, got shape {shape}")
    if shape[0] != shape[1]:
        raise InputError(f"{name}: expected a square matrix, got shape {shape[0]} x {shape[1]}")
    if n is not None and shape[0] != n:
        raise InputError(f"{name}: size {shape[0]} x {shape[1]} does not match the DOF table's {n} DOF")


def check_finite(A, name: str, row_offset: int = 0) -> None:
    """An InputError naming the first entry of A that is not a finite number (its row counted from
    ``row_offset``: A a block of rows of a larger matrix)."""
    data = A.data if sp.issparse(A) else np.asarray(A)
    if not np.all(np.isfinite(data)):
        bad = "NaN" if np.any(np.isnan(data)) else "Inf"
        if sp.issparse(A):
            coo = A.tocoo()
            k = int(np.flatnonzero(~np.isfinite(coo.data))[0])
            i, j = int(coo.row[k]), int(coo.col[k])
        else:
            i, j = (int(v) for v in np.argwhere(~np.isfinite(np.asarray(A)))[0])
        raise InputError(f"{name}: contains {bad} at row {row_offset + i + 1}, column {j + 1}; expected finite "
                         "numbers")


def asymmetry(A) -> float:
    """max |A - A'| / max |A|."""
    scale = _max_abs(A)
    if scale == 0:
        return 0.0
    return _max_abs(A - A.T) / scale


def symmetric_input(A, name: str, why: str):
    """``A`` if symmetric, (A + A') / 2 if it differs from that by round-off (up to INPUT_SYMMETRY_TOL relative);
    otherwise InputError naming the matrix, its asymmetry and ``why`` it must be symmetric."""
    a = asymmetry(A)
    if a > INPUT_SYMMETRY_TOL:
        raise InputError(f"{name}: not symmetric (max |A - A'| / max |A| = {a:.2e}, more than {INPUT_SYMMETRY_TOL:g}); "
                         f"{why}")
    if a == 0.0:
        return A
    S = 0.5 * (A + A.T)
    return S.tocsr() if sp.issparse(S) else np.asarray(S)


def check_mass(M, name: str = "mass") -> None:
    """Symmetric and positive semi-definite (fully checked up to DENSE_PSD_CHECK_MAX DOF; beyond that
    by the necessary conditions m_ii >= 0 and m_ij^2 <= m_ii m_jj)."""
    a = asymmetry(M)
    if a > INPUT_SYMMETRY_TOL:
        raise InputError(f"{name}: the mass matrix is not symmetric (max |M - M'| / max |M| = {a:.2e}, more than "
                         f"{INPUT_SYMMETRY_TOL:g}); expected a symmetric mass matrix")
    d = M.diagonal() if sp.issparse(M) else np.diag(M)
    scale = max(float(np.max(np.abs(d))), _max_abs(M), np.finfo(float).tiny)
    if np.any(d < -1e-12 * scale):
        i = int(np.argmin(d))
        raise InputError(f"{name}: negative diagonal {d[i]:.4g} at row {i + 1}; expected a positive "
                         "semi-definite mass matrix")
    n = M.shape[0]
    if n <= DENSE_PSD_CHECK_MAX:
        Md = M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)
        import scipy.linalg as la          # only here: the API reads this module's rules, not its checks
        w = la.eigvalsh(0.5 * (Md + Md.T))
        if w[0] < -1e-9 * max(w[-1], np.finfo(float).tiny):
            raise InputError(f"{name}: the mass matrix is not positive semi-definite (lowest eigenvalue "
                             f"{w[0]:.4g}, highest {w[-1]:.4g})")
        return
    coo = sp.coo_matrix(M)
    off = coo.row != coo.col
    r, c, v = coo.row[off], coo.col[off], coo.data[off]
    viol = v * v > d[r] * d[c] * (1 + 1e-9) + 1e-300
    if np.any(viol):
        k = int(np.flatnonzero(viol)[0])
        raise InputError(f"{name}: not positive semi-definite: |M[{r[k] + 1},{c[k] + 1}]| exceeds "
                         "sqrt(M_ii M_jj)")
