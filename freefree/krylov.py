"""Block Krylov-Schur: the largest eigenvalues of an operator C applied to blocks of vectors.

Shift-invert turns the lowest modes of K q = lambda M q into the largest eigenvalues nu of

    C = (K - sigma M)^-1 M,     nu = 1 / (lambda - sigma)

and every application of C is a pass over the factor of K - sigma M. A pass streams the whole factor from
memory, and a block of b vectors costs little more than one vector (the pass is memory-bound), so this
solver applies C to blocks of b vectors: ``block_passes`` passes instead of ARPACK's one per vector.

Method (Stewart's Krylov-Schur, block form). An orthonormal basis Q and a projected matrix H satisfy

    C Q_j = Q_j H_j + V E_j'        (V: the next block, orthogonal to Q_j)

Each expansion applies C to the last block, orthogonalizes the result against the whole basis (classical
Gram-Schmidt twice) and orthonormalizes it within the block (Householder QR); the coefficients fill H.
The Euclidean inner product is used for a symmetric pencil too: C is self-adjoint only in the M-inner
product and only to the accuracy of the solves, and an M-orthonormalization of blocks whose columns are
nearly dependent (they are, when the spectrum is wide) loses the Krylov relation; Householder QR does not.
After each block the Ritz pairs (theta, Q y) of H are tested: the residual of a pair is
||C Q y - theta Q y|| = ||[H y - theta y; E_j' y]||. When the basis is full (m vectors) and the wanted k
have not converged, it is cut to the l best Schur vectors (a real Schur form of H ordered so that they
come first, which keeps complex pairs together) and expanded again from V:

    C (Q Y_l) = (Q Y_l) T_l + V (E' Y_l)

Converged when the residual is at most tol |theta_i| (or the round-off floor 100 eps |theta_1|) for each
of the k wanted pairs.

:func:`arnoldi_pairs` gives the same result type from ARPACK's single-vector Arnoldi (scipy ``eigs``), which
is faster where a block of b right-hand sides costs more than a few single solves (PARDISO here).

Example: the 3 lowest eigenvalues lambda = 1, 2, 3 of diag(1..200) by shift-invert about sigma = 0
(C = diag(1 / lambda)), in blocks of 4:

>>> import numpy as np
>>> lam = np.arange(1.0, 201.0)
>>> r = block_krylov_schur(lambda V: V / lam[:, None], 200, 3, block=4, hermitian=True)
>>> np.round(1.0 / r.values, 10).tolist(), r.stats.block_passes < 20
([1.0, 2.0, 3.0], True)
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as la

from .errors import SolverError

# apply(V) -> C V for a block V (n x b)
Apply = Callable[[np.ndarray], np.ndarray]


@dataclass
class KrylovStats:
    """What the solve cost: the passes over the factor and the time in them and in orthogonalization."""

    block_size: int
    basis_size: int
    block_passes: int
    restarts: int
    solve_seconds: float
    orthogonalization_seconds: float
    converged: int
    max_residual: float
    note: str | None = None         # why this solver ran instead of the one asked for

    def to_dict(self) -> dict:
        out = {"block_size": self.block_size, "basis_size": self.basis_size, "block_passes": self.block_passes,
               "restarts": self.restarts, "solve_seconds": self.solve_seconds,
               "orthogonalization_seconds": self.orthogonalization_seconds, "converged": self.converged,
               "max_ritz_residual": self.max_residual}
        if self.note:
            out["note"] = self.note
        return out


@dataclass
class RitzPairs:
    """The k wanted eigenpairs of C, largest |theta| first; vectors of unit 2-norm (complex where theta is)."""

    values: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    stats: KrylovStats


def default_block_size(k: int) -> int:
    """Wide enough for a six-fold rigid-body eigenvalue and to make a pass serve many vectors."""
    return int(min(16, max(8, -(-k // 3))))


class _Basis:
    """An orthonormal basis Q (n x cap), grown a block at a time by block Gram-Schmidt."""

    def __init__(self, n: int, cap: int):
        self.Q = np.empty((n, cap), order="F")
        self.size = 0

    def _project_out(self, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W - Q (Q' W), twice (classical Gram-Schmidt with reorthogonalization); the coefficients too."""
        j = self.size
        h = np.zeros((j, W.shape[1]))
        if j:
            Q = self.Q[:, :j]
            for _ in range(2):
                c = Q.T @ W
                W = W - Q @ c
                h += c
        return W, h

    def append(self, W: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Orthogonalize W against the basis and append it as an orthonormal block V: W = Q h + V R.

        Within the block, Householder QR with column pivoting (backward stable: the relation holds to
        round-off however ill-conditioned the block, as blocks of a shift-inverted operator with a wide
        spectrum are; and rank-revealing). A direction at round-off of the block's size is lost (the Krylov
        space closed there): a random vector orthogonal to the basis takes its place, with a zero row in R."""
        b = W.shape[1]
        floor = 1e-13 * max(float(np.max(np.linalg.norm(W, axis=0), initial=0.0)), np.finfo(float).tiny)
        W, h = self._project_out(W)
        # pivoted: |R_ij| <= |R_ii| for j >= i, so a row with a small diagonal is small throughout
        V, Rp, piv = la.qr(W, mode="economic", pivoting=True)
        R = np.empty_like(Rp)
        R[:, piv] = Rp
        weak = np.abs(np.diag(Rp)) < 1e-3 * max(float(np.abs(Rp).max(initial=0.0)), floor)
        if weak.any():            # small directions: orthogonal to Q only to eps / |R_ii|; once more
            V, c = self._project_out(V)
            V, R2 = la.qr(V, mode="economic")
            h += c @ R
            R = R2 @ R
        lost = np.abs(np.diag(Rp)) <= floor if not weak.any() else np.linalg.norm(R, axis=1) <= floor
        if lost.any():
            R[lost, :] = 0.0
            X = rng.standard_normal((W.shape[0], int(lost.sum())))
            self.Q[:, self.size:self.size + b] = V
            keep = self.size + np.flatnonzero(~lost)
            for _ in range(2):
                Q = np.hstack([self.Q[:, :self.size], self.Q[:, keep]])
                X = X - Q @ (Q.T @ X)
            V[:, lost] = np.linalg.qr(X)[0]
        self.Q[:, self.size:self.size + b] = V
        self.size += b
        return h, R


def block_krylov_schur(apply: Apply, n: int, k: int, *, hermitian: bool, block: int | None = None, basis_size: int | None = None, tol: float = 1e-10,
                       max_restarts: int = 200, seed: int = 12345) -> RitzPairs:
    """The k eigenvalues of largest modulus of C (``apply``) and their vectors.

    Parameters
    ----------
    apply : C applied to a block of vectors, ``apply(V)``.
    n, k : operator size and number of eigenpairs wanted (k < n).
    hermitian : C is self-adjoint in some inner product (C = (K - sigma M)^-1 M with K, M symmetric):
        its eigenvalues are real, and are returned as such.
    block : vectors per pass (default :func:`default_block_size`).
    basis_size : basis vectors before a restart (default about 2.5 k, at least k + 3 blocks).
    tol : relative residual ||C x - theta x|| / |theta| at convergence.
    """
    if not 1 <= k < n:
        raise SolverError(f"block Krylov-Schur: need 1 <= k < n, got k = {k}, n = {n}")
    b = min(block or default_block_size(k), max(1, (n - k) // 3) if n > k + 3 else 1)
    m = basis_size or max(3 * k, k + 4 * b)
    m = max(min(m, n - b), min(k + b, n - b))
    if m < k + 1:
        raise SolverError(f"block Krylov-Schur: the operator ({n}) is too small for {k} modes; use the dense path")
    rng = np.random.default_rng(seed)
    basis = _Basis(n, m + b)
    H = np.zeros((m + b, m + b))
    basis.append(rng.standard_normal((n, b)), rng)
    filled = 0                      # columns of H known (basis vectors whose images C q are in the relation)
    locked = 0                      # leading basis vectors of converged Schur vectors: C Q_L = Q_L T_L
    passes = restarts = 0
    t_solve = t_orth = 0.0
    while True:
        j = basis.size
        cols = slice(filled, filled + b)
        t0 = time.perf_counter()
        W = np.asarray(apply(basis.Q[:, cols]), dtype=float)
        t1 = time.perf_counter()
        passes += 1
        h, R = basis.append(W, rng)
        H[:j, cols] = h
        H[j:j + b, cols] = R
        filled += b
        p = filled                     # the projected problem is H[:p, :p]; the next block is Q[:, p:p+b]
        if p < k:
            t_orth += time.perf_counter() - t1
            t_solve += t1 - t0
            continue
        theta, Y, T = _ritz_locked(H[:p, :p], locked, hermitian)
        # ||C Q Y - Q Y T|| = ||[H Y - Y T; E Y]|| per column (Q orthonormal; T = diag(theta), or in the
        # self-adjoint case a 2 x 2 block for a near-double eigenvalue that came out as a complex pair)
        res = np.linalg.norm(np.vstack([H[:p, :p] @ Y - Y @ T, H[p:p + b, :p] @ Y]), axis=0)
        # the round-off floor: no residual falls below about eps times the size of the active columns of H
        floor = 10 * np.finfo(float).eps * float(np.linalg.norm(H[:p, locked:p], 2))
        rel = res[:k] / np.maximum(np.abs(theta[:k]), np.finfo(float).tiny)
        n_ok = int(np.count_nonzero(res[:k] <= np.maximum(tol * np.abs(theta[:k]), floor)))
        t_orth += time.perf_counter() - t1
        t_solve += t1 - t0
        if n_ok == k:
            stats = KrylovStats(b, m, passes, restarts, t_solve, t_orth, n_ok, float(np.max(rel)))
            return RitzPairs(theta[:k], basis.Q[:, :p] @ Y[:, :k], res[:k], stats)
        if filled + b <= m:
            continue
        if restarts >= max_restarts:
            raise SolverError(f"block Krylov-Schur did not converge: {n_ok} of {k} eigenpairs after "
                              f"{restarts} restarts (largest relative residual {float(np.max(rel)):.1e})")
        l = min(max(k + n_ok // 2, (k + m) // 2), m - b)
        t1 = time.perf_counter()
        filled, locked = _restart(basis, H, p, b, l, locked, tol)
        t_orth += time.perf_counter() - t1
        restarts += 1


def _ritz(Hp: np.ndarray, hermitian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ritz values of the projected matrix, largest modulus first, unit eigenvectors Y and the matrix T with
    H Y = Y T (diag(theta)).

    H is not symmetrized even when C is self-adjoint: the computed operator is so only to the accuracy of
    the solves, and the eigenvectors of the symmetric part would not satisfy the Krylov relation (their
    true residual is that asymmetry, far above the tolerance for the smaller Ritz values). In the
    self-adjoint case the values are real to that accuracy: a near-double eigenvalue that comes out as a
    complex pair re +- i im gives the real and imaginary parts of its vector, which span its invariant
    subspace, with the 2 x 2 block [[re, im], [-im, re]] of T and the value re twice (the caller resolves the
    pair by a Rayleigh-Ritz in the M-inner product)."""
    theta, Y = la.eig(Hp)
    order = np.argsort(-np.abs(theta), kind="stable")
    theta, Y = theta[order], Y[:, order]
    if not hermitian:
        Y = Y / np.linalg.norm(Y, axis=0)
        return theta, Y, np.diag(theta)
    Yr = np.empty(Y.shape)
    T = np.diag(theta.real)
    i = 0
    while i < theta.size:
        j = i + 1
        if theta[i].imag != 0 and j < theta.size and theta[j] == np.conj(theta[i]):
            Yr[:, i], Yr[:, j] = Y[:, i].real, Y[:, i].imag
            s = np.array([np.linalg.norm(Yr[:, i]), np.linalg.norm(Yr[:, j])])
            Yr[:, i:j + 1] /= s
            re, im = theta[i].real, theta[i].imag
            # H (y_re + i y_im) = (re + i im)(y_re + i y_im): H [y_re y_im] = [y_re y_im] [[re, im], [-im, re]]
            # columns divided by s: the block becomes S T0 S^-1
            T[i:j + 1, i:j + 1] = np.array([[re, im * s[0] / s[1]], [-im * s[1] / s[0], re]])
            i += 2
        else:
            y = Y[:, i].real if np.any(Y[:, i].real) else Y[:, i].imag   # a lone complex value: its span
            Yr[:, i] = y / np.linalg.norm(y)
            i += 1
    return theta.real, Yr, T


def _restart(basis: _Basis, H: np.ndarray, p: int, b: int, l: int, locked: int,
             tol: float) -> tuple[int, int]:
    """Cut the basis to the l best Schur directions and the next block V (Krylov-Schur), the locked ones
    kept as they are; the leading new Schur vectors that have converged join them (their coupling to V is
    set to zero: C Q_L = Q_L T_L), so that later Ritz values come from the active part alone, whose size
    sets their round-off. Returns the new numbers of known columns of H and of locked vectors."""
    nl = locked
    E = H[p:p + b, :p].copy()
    keep = min(max(l - nl, 1), p - nl)                # active Schur vectors to keep
    cut = np.sort(np.abs(np.linalg.eigvals(H[nl:p, nl:p])))[::-1][keep - 1]
    for slack in (1e-12, 1e-8, 1e-4):
        try:
            T22, Z22, sdim = la.schur(H[nl:p, nl:p], output="real",
                                      sort=lambda re, im: np.hypot(re, im) >= cut * (1 - slack))
            break
        except la.LinAlgError:                        # reordering failed on a near-tie: widen the cut
            continue
    else:
        raise SolverError("block Krylov-Schur: the Schur form could not be reordered for a restart")
    la_ = max(0, min(int(sdim) or keep, l - nl))      # l <= m - b: room for the next block
    if 0 < la_ < T22.shape[0] and T22[la_, la_ - 1] != 0:  # never cut a complex pair's 2 x 2 block
        la_ -= 1
    l = nl + la_
    Z = np.zeros((p, l))
    Z[:nl, :nl] = np.eye(nl)
    Z[nl:, nl:] = Z22[:, :la_]
    T = np.zeros((l, l))
    T[:nl, :nl] = H[:nl, :nl]
    T[:nl, nl:] = H[:nl, nl:p] @ Z22[:, :la_]
    T[nl:, nl:] = T22[:la_, :la_]
    E = E @ Z
    # lock the leading converged active Schur vectors (a 2 x 2 block of a complex pair together)
    i = nl
    while i < l:
        w = 2 if i + 1 < l and T[i + 1, i] != 0 else 1
        size = np.abs(np.linalg.eigvals(T[i:i + w, i:i + w])).min()
        if np.linalg.norm(E[:, i:i + w]) > tol * size:      # locked only at the tolerance itself
            break
        E[:, i:i + w] = 0.0
        i += w
    locked = i
    Q = basis.Q
    V = Q[:, p:p + b].copy()
    Q[:, :l] = Q[:, :p] @ Z
    Q[:, l:l + b] = V
    basis.size = l + b
    H[:] = 0.0
    H[:l, :l] = T
    H[l:l + b, :l] = E
    return l, locked


def _ritz_locked(Hp: np.ndarray, nl: int, hermitian: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_ritz` of H = [[T_L, H_12], [0, H_22]] with nl locked columns: the locked pairs from T_L, the
    active ones from H_22, each completed to an eigenvector of H, [y_1; y_2] with
    T_L y_1 - y_1 T_a = -H_12 y_2 (a Sylvester equation per 1 x 1 or 2 x 2 block of T_a)."""
    if nl == 0:
        return _ritz(Hp, hermitian)
    p = Hp.shape[0]
    tl, yl, Tl = _ritz(Hp[:nl, :nl], hermitian)
    ta, ya, Ta = _ritz(Hp[nl:, nl:], hermitian)
    dtype = complex if np.iscomplexobj(ya) or np.iscomplexobj(Ta) else float
    Ya = np.zeros((p, ta.size), dtype=dtype)
    Ya[nl:] = ya
    rhs = -Hp[:nl, nl:] @ ya
    i = 0
    while i < ta.size:
        w = 2 if i + 1 < ta.size and Ta[i + 1, i] != 0 else 1
        if w == 1:        # (T_L - theta) y_1 = rhs; least squares, for theta repeated among the locked ones
            Ya[:nl, i] = np.linalg.lstsq(Hp[:nl, :nl] - Ta[i, i] * np.eye(nl), rhs[:, i], rcond=1e-12)[0]
        else:
            Ya[:nl, i:i + w] = la.solve_sylvester(Hp[:nl, :nl], -Ta[i:i + w, i:i + w], rhs[:, i:i + w])
        i += w
    Y = np.hstack([np.vstack([yl, np.zeros((p - nl, tl.size))]).astype(dtype), Ya])
    T = la.block_diag(Tl, Ta)
    s = np.linalg.norm(Y, axis=0)
    Y, T = Y / s, T * s[:, None] / s[None, :]       # unit columns: H (Y S^-1) = (Y S^-1)(S T S^-1)
    theta = np.concatenate([tl, ta])
    order = np.argsort(-np.abs(theta), kind="stable")
    return theta[order], Y[:, order], T[np.ix_(order, order)]


class _TimedApply:
    """C applied to one vector, counting the passes and the time in them."""

    def __init__(self, apply: Apply):
        self.apply, self.passes, self.seconds = apply, 0, 0.0

    def __call__(self, v: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = np.asarray(self.apply(np.asarray(v, dtype=float).ravel()), dtype=float).ravel()
        self.seconds += time.perf_counter() - t0
        self.passes += 1
        return out


def arnoldi_pairs(apply: Apply, n: int, k: int, *, tol: float = 1e-12, ncv: int | None = None,
                  seed: int = 12345) -> RitzPairs:
    """The k eigenvalues of largest modulus of a nonsymmetric C (``apply``, one vector per pass) by ARPACK's
    implicitly restarted Arnoldi (scipy ``eigs``): the single-vector counterpart of
    :func:`block_krylov_schur` with the same result type. Complex eigenvalues come in conjugate pairs,
    their vectors complex.

    Example: the 3 eigenvalues of largest modulus of diag(1 / (1..200)):

    >>> import numpy as np
    >>> lam = np.arange(1.0, 201.0)
    >>> r = arnoldi_pairs(lambda v: v / lam, 200, 3)
    >>> np.round(1.0 / r.values.real, 10).tolist()
    [1.0, 2.0, 3.0]
    """
    import scipy.sparse.linalg as spla
    if not 1 <= k < n - 1:
        raise SolverError(f"Arnoldi: need 1 <= k < n - 1, got k = {k}, n = {n}")
    ncv_used = min(n, ncv or max(2 * k + 1, k + 20))
    counted = _TimedApply(apply)
    op = spla.LinearOperator((n, n), matvec=counted, dtype=float)
    v0 = np.random.default_rng(seed).standard_normal(n)
    t0 = time.perf_counter()
    try:
        theta, X = spla.eigs(op, k=k, which="LM", tol=tol, ncv=ncv_used, v0=v0)
    except spla.ArpackNoConvergence as exc:
        raise SolverError(f"Arnoldi did not converge: {exc}") from None
    total = time.perf_counter() - t0
    order = np.argsort(-np.abs(theta), kind="stable")
    theta, X = theta[order], X[:, order]
    if np.all(np.abs(theta.imag) <= 1e-14 * np.abs(theta)):
        theta, X = theta.real, X.real
    stats = KrylovStats(1, ncv_used, counted.passes, 0, counted.seconds, total - counted.seconds, k, tol)
    return RitzPairs(theta, X, np.full(k, np.nan), stats)
