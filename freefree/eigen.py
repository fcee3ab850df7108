"""Eigen solves of the ERD system  Ktilde q = lambda Mtilde q  (lowest modes first).

Uncontrolled models in gravity have negative (pendulum) eigenvalues and rigid-body modes make K
singular, so sigma = 0 is no shift to use. The shift sigma is placed *below* the lowest eigenvalue:

    sigma = 1.25 min(lambda_RR, 0) - (2 pi f_shift)^2

where lambda_RR are the Rayleigh-Ritz eigenvalues of the rigid-body subspace {I; phi_mr} (upper bounds
of the pendulum eigenvalues). Then K - sigma M is positive definite, and its inertia (the number of
negative pivots: a Sturm count) proves it: if a pivot is negative, an eigenvalue lies below sigma and the
shift is lowered. Shift-invert on C = (K - sigma M)^-1 M returns the eigenvalues nearest sigma, i.e.
the lowest ones: nu = 1 / (lambda - sigma).

Sparse path: shift-invert on the bordered operator of :mod:`freefree.shift_invert` (one factorization of
A_mm = K_mm - sigma M_mm serves every solve, a block of vectors at once); inertia(A) = inertia(A_mm) +
inertia(S) is the Sturm count. The Ritz vectors are purified by one more pass and their values taken from a
Rayleigh-Ritz in the M-inner product (:func:`refined_ritz`). A nonsymmetric K (follower prestress) is
solved the same way on one LU of A_mm, its left modes by transposed solves with the same factor
(:func:`_general_shift_invert`); LAPACK's ggev (every pair) only for small systems or when most modes are
asked for. A controlled symmetric system's rigid-body modes {I; phi_mr}, exact null vectors of K, are
deflated from the Krylov solve and taken by Rayleigh-Ritz (:mod:`freefree.deflation`).

Dense path (small symmetric models): LAPACK on the same shifted pencil, eigh(M, A), nu = 1/(lambda - sigma).
Eigenvalues are lambda = sigma + 1/nu of the shifted pencil (accurate to about eps |sigma| for the
lowest modes); vectors are mass-normalised, q' Mtilde q = 1.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la
import scipy.sparse.linalg as spla
from scipy.optimize import linear_sum_assignment
from threadpoolctl import threadpool_limits

from .deflation import DeflatedShiftInvert, RigidDeflation
from .erd import Bordered
from .errors import InputError, SolverError
from .factor import FillOrdering, check_memory, choose_backend
from .krylov import RitzPairs, arnoldi_pairs, block_krylov_schur
from .refinement import refined_modes
from .shift_invert import BorderedShiftInvert, mass_scaling, purified
from .threads import sequential_openblas

TWO_PI = 2.0 * np.pi
DENSE_MAX = 400           # ERD systems up to this size go to LAPACK (the crossover measured in benchmarks/)
GGEV_MAX = 200            # nonsymmetric systems up to this size: every pair by LAPACK ggev
# relative Ritz residual at convergence of every sparse solver when the spec's tol is 0: the eigenvalues come
# out quadratic in it (to about 1e-14 relative at the benchmark families), and ARPACK's own default, machine
# epsilon, costs a fifth more solves there (shell cylinder: 94 against 78) for digits no result prints
DEFAULT_TOL = 1e-12
RESIDUAL_LIMIT = 1e-3     # relative residual of K q - lambda M q above which a solve's modes are refused


@dataclass
class EigenSolution:
    eigenvalues: np.ndarray       # real (symmetric) or complex (nonsymmetric), ascending by real part
    vectors: np.ndarray           # (R+M) x k, mass-normalised: q' Mtilde q = 1
    solver: dict = field(default_factory=dict)
    left_vectors: np.ndarray | None = None   # nonsymmetric: psi with psi' K = lambda psi' M, psi' M q = I

    @property
    def is_complex(self) -> bool:
        return np.iscomplexobj(self.eigenvalues)


def rigid_subspace_eigenvalues(K: Bordered, M: Bordered, phi: np.ndarray) -> np.ndarray:
    """Rayleigh-Ritz eigenvalues of (K, M) on Phi = [I; phi_mr]: upper bounds of the lowest ones."""
    R = K.n_r
    Phi = np.vstack([np.eye(R), phi])
    k = Phi.T @ K.matvec(Phi)
    m = Phi.T @ M.matvec(Phi)
    k = 0.5 * (k + k.T)
    m = 0.5 * (m + m.T)
    try:
        return la.eigvalsh(k, m)
    except la.LinAlgError:
        return np.linalg.eigvals(np.linalg.pinv(m) @ k).real


def initial_shift(lambda_rr: np.ndarray | None, shift_hz: float) -> float:
    low = 0.0 if lambda_rr is None or lambda_rr.size == 0 else min(float(np.min(lambda_rr)), 0.0)
    return 1.25 * low - (TWO_PI * shift_hz) ** 2


def _normalised(K: Bordered, M: Bordered, lam: np.ndarray, V: np.ndarray, sigma: float):
    """Sort, mass-normalise V (q' M q = 1) and return (lambda, V, max residual): the residual
    ||K q - lambda M q|| relative to (|lambda| + |sigma|) ||M q||, the scale of the shifted pencil.

    The eigenvalues are those of the shifted pencil, lambda = sigma + 1/nu: for the lowest modes they are
    accurate to about eps |sigma|, far better than a Rayleigh quotient q'Kq, whose round-off scales with
    the stiffest element (eps ||K||)."""
    order = np.argsort(lam)
    lam, V = lam[order], V[:, order]
    V, MV = _mass_normalised(V, None, M)
    return lam, V, relative_residual(K, MV, lam, V, sigma)


def relative_residual(K: Bordered, MV: np.ndarray, lam: np.ndarray, V: np.ndarray, sigma: float) -> float:
    """max over the modes of ||K q - lambda M q|| / ((|lambda| + |sigma|) ||M q||)."""
    res = K.matvec(V) - MV * lam
    scale = np.maximum((np.abs(lam) + abs(sigma)) * np.linalg.norm(MV, axis=0), np.finfo(float).tiny)
    return float(np.max(np.linalg.norm(res, axis=0) / scale, initial=0.0))


def checked_residual(residual: float, limit: float = RESIDUAL_LIMIT) -> float:
    """``residual`` (:func:`relative_residual` of a solve's modes), or SolverError above ``limit``: modes
    that far from satisfying K q = lambda M q are not a result (the accurate ones are below 1e-5)."""
    if not residual <= limit:
        raise SolverError(f"the eigen solve's modes do not satisfy K q = lambda M q: relative residual "
                          f"{residual:.3g} (at most {limit:g} expected); try eigen.method 'dense' or another "
                          "eigen.shift_hz")
    return residual


def _dense_symmetric(K: Bordered, M: Bordered, k: int, sigma: float, max_tries: int):
    Kd, Md = K.to_dense(), M.to_dense()
    Kd = 0.5 * (Kd + Kd.T)
    Md = 0.5 * (Md + Md.T)
    n = Kd.shape[0]
    for attempt in range(max_tries):
        A = Kd - sigma * Md
        try:
            nu, V = la.eigh(Md, A, subset_by_index=[n - k, n - 1], driver="gvx")
            return sigma + 1.0 / nu, V, sigma, attempt
        except la.LinAlgError:        # A not positive definite: an eigenvalue lies below sigma
            w = la.eigvalsh(A)
            sigma = sigma - 2.0 * abs(sigma) - 1.0
            if attempt == max_tries - 1:
                raise SolverError(f"no shift below the lowest eigenvalue found ({int((w < 0).sum())} "
                                  "negative pivots)") from None
    raise SolverError("unreachable")


def _sparse_symmetric(K: Bordered, M: Bordered, k: int, sigma: float, backend: str, tol: float,
                      max_tries: int, settings: "KrylovSettings", operator: "BorderedShiftInvert | None" = None,
                      ordering: FillOrdering | None = None, null_vectors: np.ndarray | None = None):
    """Shift-invert on (K - sigma M)^-1 M, the shift lowered until the Sturm count finds no eigenvalue
    below it (each new factorization on the fill ordering of the one before). ``null_vectors``: known exact
    null vectors of K (a controlled system's rigid-body modes), deflated from the Krylov solve
    (:mod:`freefree.deflation`). Returns (lambda, V, sigma, operator, tries, solver record)."""
    for attempt in range(max_tries):
        if operator is not None and attempt == 0:
            op, sigma = operator, operator.sigma
        else:
            op = BorderedShiftInvert(K, M, sigma, backend, ordering=ordering)
        ordering = op.factor.fill_ordering or ordering
        if op.n_negative:                      # Sturm count: eigenvalues below the shift
            sigma = sigma - 2.0 * abs(sigma) - 1.0
            continue
        deflation = None if null_vectors is None else RigidDeflation.of(K, M, null_vectors)
        if deflation is None:
            lam, V, record = _krylov_symmetric(K, M, op, k, tol, settings)
        else:
            lam, V = deflation.rigid_pairs()
            lam, V = lam[:k], V[:, :k]                # ascending: the k lowest when k < R
            record = {"deflated_modes": deflation.size}
            if k > deflation.size:              # the elastic modes, on the complement of the rigid ones
                elastic = DeflatedShiftInvert(op, deflation)
                lam_e, V_e, krylov = _krylov_symmetric(K, M, elastic, k - deflation.size, tol, settings)
                lam, V = np.concatenate([lam, lam_e]), np.hstack([V, V_e])
                record.update(krylov)
        return lam, V, sigma, op, attempt, record
    raise SolverError(f"no shift below the lowest eigenvalue found after {max_tries} tries "
                      f"(last sigma {sigma:.4g})")


def _krylov_symmetric(K: Bordered, M: Bordered, op, k: int, tol: float, settings: "KrylovSettings"):
    """The k largest nu of op's (K - sigma M)^-1 M: (lambda, V, solver record), by ARPACK or block Krylov-Schur."""
    n = K.shape[0]
    if settings.algorithm == "arpack":
        with sequential_openblas():     # the Krylov loop's dense products on one thread, PARDISO on its own
            return _arpack_symmetric(K, M, op, k, op.sigma, tol or DEFAULT_TOL, settings.ncv)
    d = mass_scaling(M)[:, None]
    with sequential_openblas():
        r = block_krylov_schur(lambda V: d * op.solve(M.matvec(V / d)), n, k, hermitian=True,
                               block=settings.block, tol=tol or DEFAULT_TOL)
    lam, V = refined_ritz(op, M, r.vectors / d, k)
    return lam, V, {"library": "block Krylov-Schur shift-invert (freefree.krylov), bordered Schur solve",
                    "tol": tol or DEFAULT_TOL, **r.stats.to_dict()}


def refined_ritz(op: "BorderedShiftInvert", M: Bordered, X: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh-Ritz of C = (K - sigma M)^-1 M on span(X) in the M-inner product, where C is self-adjoint:

        X' = C X,   G = X' M X,   H = X' M X',   H y = theta G y,   lambda = sigma + 1 / theta

    returning the k largest theta's lambda and the purified vectors X' y (see :func:`purified`). The values
    are quadratic in the vectors' error and free of the round-off eps ||K|| of a Rayleigh quotient of K;
    the vectors of a repeated eigenvalue come out M-orthogonal (the mode table's effective masses need that).
    X may hold one column more than k (the two halves of a near-double pair)."""
    MX = M.matvec(X)
    Xp = np.asarray(op.solve(MX))
    G = X.T @ MX
    H = MX.T @ Xp
    try:
        theta, Y = la.eigh(0.5 * (H + H.T), 0.5 * (G + G.T))
    except la.LinAlgError:
        raise SolverError("the Ritz vectors are linearly dependent in the M-inner product (is M positive "
                          "definite on the free DOF?)") from None
    order = np.argsort(-theta)[:k]
    return op.sigma + 1.0 / theta[order], Xp @ Y[:, order]


def _arpack_symmetric(K: Bordered, M: Bordered, op: "BorderedShiftInvert", k: int, sigma: float, tol: float,
                      ncv: int | None):
    """ARPACK's implicitly restarted Lanczos (scipy eigsh), one vector per pass over the factor: the
    reference the block solver is measured and tested against."""
    n = K.shape[0]
    t0 = time.perf_counter()
    opinv = spla.LinearOperator((n, n), matvec=op.solve, dtype=float)
    mop = spla.LinearOperator((n, n), matvec=M.matvec, dtype=float)
    kop = spla.LinearOperator((n, n), matvec=K.matvec, dtype=float)
    ncv_used = ncv or min(n - 1, max(2 * k + 1, k + 20))
    v0 = np.random.default_rng(12345).standard_normal(n)  # reproducible start vector
    try:
        lam, V = spla.eigsh(kop, k=k, M=mop, sigma=sigma, OPinv=opinv, which="LM", tol=tol, ncv=ncv_used, v0=v0)
    except spla.ArpackNoConvergence as exc:
        raise SolverError(f"Lanczos did not converge: {exc}") from None
    total = time.perf_counter() - t0
    return lam, V, {"library": "ARPACK shift-invert (scipy eigsh), bordered Schur solve", "ncv": ncv_used,
                    "tol": tol, "block_size": 1, "solve_seconds": op.solve_seconds,
                    "orthogonalization_seconds": total - op.solve_seconds}


def _biorthonormal_left(Psi: np.ndarray, MV: np.ndarray, info: dict) -> np.ndarray | None:
    """Left modes scaled so that Psi' M V = I. Within a repeated eigenvalue the left and right vectors of an
    eigen solver need not be bi-orthogonal: Psi <- Psi G^-T, G = Psi' M V, makes them so. None (and a note
    in ``info``) when G cannot be inverted (defective eigenvalues)."""
    G = Psi.T @ MV
    try:
        d = np.abs(np.diag(G))
        cond = np.linalg.cond(G / np.where(d > 0, d, 1.0)[None, :])       # scale-free: columns by the diagonal
        if np.isfinite(cond) and cond < 1e10:
            return Psi @ np.linalg.inv(G).T
    except np.linalg.LinAlgError:
        pass
    info["left_vectors"] = "not bi-orthogonalisable (defective eigenvalues): no modal superposition"
    return None


def _mass_normalised(V: np.ndarray, MV: np.ndarray | None, M: Bordered | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """V / sqrt(|v^H M v|) per column, and M V scaled alike (M V from ``MV`` or computed with ``M``)."""
    if MV is None:
        MV = M.matvec(V)
    norms = np.sqrt(np.abs(np.einsum("ij,ij->j", V.conj(), MV)))
    return V / norms, MV / norms


def _dense_general(K: Bordered, M: Bordered, k: int, left: bool = True) -> EigenSolution:
    """Every eigenpair of K q = lambda M q (nonsymmetric K) by LAPACK ggev, the k lowest by real part kept,
    with the left vectors psi (psi' K = lambda psi' M), bi-orthonormalised on the kept modes: psi' M q = I
    (so psi' K q = Lambda), which a modal superposition of the nonsymmetric system needs. ``left=False``
    skips them (about a quarter of the solve's time) when no modal superposition follows."""
    n = K.shape[0]
    check_memory(8 * 2 * 4 * n * n, f"a dense general eigen solve of {n} DOF (LAPACK ggev)")
    Kd, Md = K.to_dense(), M.to_dense()
    if left:
        w, VL, V = la.eig(Kd, Md, left=True, right=True)
    else:
        w, V = la.eig(Kd, Md, left=False, right=True)
        VL = None
    finite = np.isfinite(w)
    w, V = w[finite], V[:, finite]
    order = np.lexsort((w.imag, w.real))[:k]
    w, V = w[order], V[:, order]
    V, MV = _mass_normalised(V, Md @ V)
    info = {"method": "dense-general", "library": "LAPACK ggev", "nonsymmetric": True}
    if not left:
        info["left_vectors"] = "not computed (no modal superposition asked for)"
        return EigenSolution(w, V, info, None)
    Psi = VL[:, finite][:, order].conj()
    return EigenSolution(w, V, info, _biorthonormal_left(Psi, MV, info))


def _general_shift_invert(K: Bordered, M: Bordered, k: int, sigma: float, backend: str, tol: float,
                          left: bool, settings: "KrylovSettings", max_tries: int,
                          operator: "BorderedShiftInvert | None" = None) -> EigenSolution:
    """The lowest modes of a nonsymmetric pencil by Arnoldi (ARPACK) or block Krylov-Schur on
    C = (K - sigma M)^-1 M (one LU of A_mm), nu = 1 / (lambda - sigma): the eigenvalues nearest sigma, which lies below the spectrum. A few
    more than k are computed, so that the k lowest by real part are among them and a complex pair is not
    cut. Left modes: the same on C_t = (K - sigma M)^-T M, whose eigenvalues are the same nu
    (psi' (K - sigma M) nu = psi' M), by transposed solves with the same factor; each right mode is paired
    with the left one of the same eigenvalue, then bi-orthonormalised. Complex pairs (flutter) are kept."""
    n = K.shape[0]
    want = min(k + max(2, k // 5), n - 2)
    for attempt in range(max_tries):
        try:
            op = operator if (operator is not None and attempt == 0) else \
                BorderedShiftInvert(K, M, sigma, backend, symmetric=False)
        except SolverError:                   # singular at this shift: move it
            sigma = sigma - 2.0 * abs(sigma) - 1.0
            continue
        sigma = op.sigma
        break
    else:
        raise SolverError(f"K - sigma M stays singular after {max_tries} shifts (last sigma {sigma:.4g})")
    tol = tol or DEFAULT_TOL
    d = mass_scaling(M)[:, None]
    right = _general_pairs(op.solve, M, d, want, settings, tol)
    lam = sigma + 1.0 / right.values
    order = np.lexsort((lam.imag, lam.real))
    last = lam[order[k - 1]]
    kk = k + 1 if k < order.size and abs(last.imag) > 1e-8 * abs(last) and \
        np.isclose(lam[order[k]], np.conj(last), rtol=1e-6) else k      # never cut a (true) complex pair
    order = order[:kk]
    lam, X = lam[order], right.vectors[:, order] / d
    info = {"method": "shift-invert-general", "nonsymmetric": True, "backend": op.factor.backend,
            "library": ("block Krylov-Schur" if settings.algorithm == "block" else "ARPACK Arnoldi (scipy eigs)")
            + " shift-invert on an LU (freefree.krylov), bordered Schur solve",
            "factor_nnz": getattr(op.factor, "factor_nnz", None), "factor_seconds": op.factor_seconds,
            "shift": sigma, "shift_retries": attempt, "tol": tol, "right": right.stats.to_dict()}
    if not left:
        info["left_vectors"] = "not computed (no modal superposition asked for)"
        V, _ = _mass_normalised(purified(op.solve, M, X), None, M)
        info.update(block_passes=op.n_passes, operator_solves=op.n_solves)
        return EigenSolution(lam, V, info, None)
    left_pairs = _general_pairs(op.solve_transposed, M, d, want, settings, tol)
    info["left"] = left_pairs.stats.to_dict()
    lam_left = sigma + 1.0 / left_pairs.values
    # one left mode per right mode, nearest eigenvalues (a repeated eigenvalue gets distinct left modes)
    _, pick = linear_sum_assignment(np.abs(lam[:, None] - lam_left[None, :]))
    gap = np.abs(lam_left[pick] - lam) / np.maximum(np.abs(lam), abs(sigma))
    if np.max(gap, initial=0.0) > 1e-4:
        info["left_vectors"] = "the transposed solve did not return every eigenvalue: no modal superposition"
        V, _ = _mass_normalised(purified(op.solve, M, X), None, M)
        info.update(block_passes=op.n_passes, operator_solves=op.n_solves)
        return EigenSolution(lam, V, info, None)
    try:
        lam, V, Psi = two_sided_ritz(op, M, X, left_pairs.vectors[:, pick] / d)
    except SolverError as exc:
        info["left_vectors"] = f"{exc}: no modal superposition"
        V, _ = _mass_normalised(purified(op.solve, M, X), None, M)
        info.update(block_passes=op.n_passes, operator_solves=op.n_solves)
        return EigenSolution(lam, V, info, None)
    order = np.lexsort((lam.imag, lam.real))
    lam, V, Psi = lam[order], V[:, order], Psi[:, order]
    V, MV = _mass_normalised(V, None, M)
    info.update(block_passes=op.n_passes, operator_solves=op.n_solves)
    return EigenSolution(lam, V, info, _biorthonormal_left(Psi, MV, info))


def _general_pairs(solve, M: Bordered, d: np.ndarray, want: int, settings: "KrylovSettings",
                   tol: float) -> RitzPairs:
    """The ``want`` largest eigenpairs of the mass-scaled C = D (K - sigma M)^-1 M D^-1 (``solve``: A^-1, or
    A^-T for the left modes), by block Krylov-Schur or ARPACK's Arnoldi as ``settings.algorithm`` says;
    the vectors in the scaled coordinates."""
    n = d.shape[0]
    if settings.algorithm == "arpack":
        dv = d[:, 0]
        with sequential_openblas():     # the Krylov loop's dense products on one thread, PARDISO on its own
            pairs = arnoldi_pairs(lambda v: dv * solve(M.matvec(v / dv)), n, want, tol=tol, ncv=settings.ncv)
        if vectors_independent(pairs.vectors):
            return pairs
    with sequential_openblas():
        pairs = block_krylov_schur(lambda V: d * solve(M.matvec(V / d)), n, want, hermitian=False,
                                   block=settings.block, tol=tol)
    if settings.algorithm == "arpack":
        # ARPACK computes each eigenvector from the Schur form on its own, and for a repeated eigenvalue (the
        # controlled rigid modes of a follower case) it may return one vector twice; the block solver keeps
        # the Schur basis of the whole invariant subspace
        pairs.stats.note = "ARPACK returned linearly dependent eigenvectors: solved again by block Krylov-Schur"
    return pairs


def _refined(K: Bordered, M: Bordered, sol: EigenSolution, backend: str, ordering: FillOrdering | None,
             budget_seconds: float) -> EigenSolution:
    """``sol`` with the modes whose eigenvalue double precision leaves uncertain refined by Newton's method
    with extended-precision residuals (:func:`freefree.refinement.refined_modes`,
    a mode started only while it fits in ``budget_seconds``), the left modes bi-orthonormalised again on the
    refined right ones; what was done in ``solver["refinement"]``."""
    lam, V, record = refined_modes(K, M, sol.eigenvalues, sol.vectors, backend=backend, ordering=ordering,
                                   factor_nnz=int(sol.solver.get("factor_nnz") or 0),
                                   budget_seconds=budget_seconds)
    sol.solver["refinement"] = record.to_dict()
    if not record.refined:
        return sol
    left = None if sol.left_vectors is None else _biorthonormal_left(sol.left_vectors, M.matvec(V), sol.solver)
    return EigenSolution(lam, V, sol.solver, left)


def vectors_independent(V: np.ndarray, max_condition: float = 1e10) -> bool:
    """Whether the columns of V, each scaled to unit length, are linearly independent: their condition
    number sigma_max / sigma_min at most ``max_condition`` (distinct eigenvectors are; a vector returned
    twice gives about 1e16)."""
    if V.shape[1] == 0:
        return True
    U = V / np.maximum(np.linalg.norm(V, axis=0), np.finfo(float).tiny)
    s = np.linalg.svd(U, compute_uv=False)
    return bool(s[-1] > 0 and s[0] / s[-1] <= max_condition)


def two_sided_ritz(op: "BorderedShiftInvert", M: Bordered, X: np.ndarray, Psi: np.ndarray):
    """The oblique (two-sided) Rayleigh-Ritz of C = (K - sigma M)^-1 M on the right and left modes X, Psi:

        X' = C X,   H = Psi' M X',   G = Psi' M X,   H y = theta G y,   z' H = theta z' G

    lambda = sigma + 1 / theta, accurate to the product of the right and left modes' errors (a two-sided
    Rayleigh quotient); returns lambda, the purified right modes X' Y and the left modes Psi conj(Z),
    each pair of one eigenvalue."""
    MX = M.matvec(X)
    Xp = op.solve(MX)
    H = Psi.T @ M.matvec(Xp)
    G = Psi.T @ MX
    theta, Zl, Y = la.eig(H, G, left=True, right=True)
    if not np.all(np.isfinite(theta)) or np.any(theta == 0):
        raise SolverError("the left and right modes are not bi-orthogonalisable (Psi' M X singular)")
    return op.sigma + 1.0 / theta, Xp @ Y, purified(op.solve_transposed, M, Psi @ Zl.conj())


@dataclass
class KrylovSettings:
    """How the sparse solves run: ``algorithm`` "auto", "block" (block Krylov-Schur) or "arpack" (scipy eigsh,
    one vector per pass); the block size (None: chosen from the number of modes) and ARPACK's ncv.

    "auto" is ARPACK (Lanczos for a symmetric pencil, Arnoldi for a nonsymmetric one): measured here
    (benchmarks/eigen_erd.py, benchmarks/nonsymmetric_eigen.py), PARDISO's solve of a block of b right-hand
    sides costs about b/3 to b/2 single solves, so a block pass saves little while the block method needs
    about twice ARPACK's vectors (a 20k-DOF follower case: Arnoldi 4.8 s, block Krylov-Schur 9.8 s)."""

    algorithm: str = "auto"
    block: int | None = None
    ncv: int | None = None


def uses_dense(n: int, n_modes: int, method: str = "auto", dense_max: int = DENSE_MAX) -> bool:
    return method == "dense" or (method == "auto" and (n <= dense_max or n_modes >= n - 1))


def uses_ggev(n: int, n_modes: int) -> bool:
    """A nonsymmetric system small enough, or asked for enough of its modes, that every pair by LAPACK ggev
    is the better buy than shift-invert."""
    return n <= GGEV_MAX or 3 * n_modes >= n


def lowest_modes(K: Bordered, M: Bordered, n_modes: int, *, symmetric: bool = True,
                 lambda_rr: np.ndarray | None = None, shift: float | None = None, shift_hz: float = 1.0,
                 method: str = "auto", backend: str = "auto", tol: float = 0.0,
                 ncv: int | None = None, dense_max: int = DENSE_MAX, threads: int | None = 1,
                 max_tries: int = 8, operator: BorderedShiftInvert | None = None,
                 left_vectors: bool = True, algorithm: str = "auto", block: int | None = None,
                 ordering: FillOrdering | None = None, null_vectors: np.ndarray | None = None,
                 refine: bool = True) -> EigenSolution:
    """The ``n_modes`` lowest modes of the ERD system (K, M).

    ``lambda_rr`` (Rayleigh-Ritz eigenvalues of the rigid subspace) or ``shift`` set sigma; ``method`` is
    "auto", "dense" or "lanczos" (the sparse shift-invert path, whatever its algorithm); ``backend`` the
    sparse factorization ("auto": PARDISO if installed, else SuperLU). ``threads`` limits the BLAS/MKL thread pools during the solve.
    ``operator`` is a shift-invert operator already factorized for this (K, M); ``ordering`` the fill
    ordering of an earlier factorization of the model (:class:`freefree.factor.FillOrdering`).
    ``left_vectors``: a nonsymmetric K also gets its bi-orthonormal left modes (for a modal FRF).
    ``null_vectors``: known exact null vectors of a symmetric K (a controlled system's rigid-body modes
    {I; phi_mr}); the sparse path deflates them from its Krylov solve and takes them by Rayleigh-Ritz
    (:mod:`freefree.deflation`; ignored when they are not null vectors to round-off).
    ``algorithm``: "auto" or "arpack" (ARPACK: eigsh, or eigs for a nonsymmetric pencil, one vector per
    pass) or "block" (block Krylov-Schur, ``block`` vectors per pass), see :class:`KrylovSettings`.
    ``refine``: a nonsymmetric K's modes whose eigenvalue double precision leaves uncertain (about
    eps lambda_max / lambda_i above 1e-9) are refined by Newton's method with extended-precision residuals
    (:mod:`freefree.refinement`; ggev's only up to GGEV_MAX DOF).

    A nonsymmetric K (follower prestress) is solved by shift-invert on one LU (sparse, or dense with
    method "dense"), or by LAPACK ggev when the system is small or most of its modes are asked for.
    """
    n = K.shape[0]
    if n_modes < 1:
        raise InputError(f"eigen.n_modes must be at least 1, got {n_modes}")
    if n_modes > n:
        raise InputError(f"eigen.n_modes = {n_modes} is more than the {n} DOF of the ERD system")
    if method not in ("auto", "dense", "lanczos"):
        raise InputError(f"eigen.method: expected auto, dense or lanczos, got {method!r}")
    if algorithm not in ("auto", "block", "arpack"):
        raise InputError(f"eigen algorithm: expected auto, block or arpack, got {algorithm!r}")
    if algorithm == "auto":
        algorithm = "arpack"
    settings = KrylovSettings(algorithm, block, ncv)
    t0 = time.perf_counter()
    sigma = initial_shift(lambda_rr, shift_hz) if shift is None else float(shift)
    if not symmetric:
        with threadpool_limits(limits=threads):
            ggev = uses_ggev(n, n_modes)
            if ggev:
                name = "dense"
                sol = _dense_general(K, M, n_modes, left=left_vectors)
            else:
                name = "dense" if uses_dense(n, n_modes, method, dense_max) else choose_backend(backend)
                sol = _general_shift_invert(K, M, n_modes, sigma, name, tol, left_vectors, settings, max_tries,
                                            operator)
            if not refine:
                sol.solver["refinement"] = {"off": True}
            elif not ggev or n <= GGEV_MAX:      # not every mode of a large ggev solve
                sol = _refined(K, M, sol, name, ordering, budget_seconds=max(1.0, time.perf_counter() - t0))
            if not ggev:
                sol.solver["max_relative_residual"] = checked_residual(relative_residual(
                    K, M.matvec(sol.vectors), sol.eigenvalues, sol.vectors, sol.solver["shift"]))
        sol.solver["seconds"] = time.perf_counter() - t0
        sol.solver["threads"] = threads
        return sol
    use_dense = uses_dense(n, n_modes, method, dense_max)
    if not use_dense and n_modes >= n - 1:
        raise InputError(f"eigen.n_modes = {n_modes}: Lanczos needs n_modes < {n - 1}; use method 'dense'")
    with threadpool_limits(limits=threads):
        if use_dense:
            lam, V, sigma_used, tries = _dense_symmetric(K, M, n_modes, sigma, max_tries)
            info = {"method": "dense", "library": "LAPACK sygvx on (M, K - sigma M)", "backend": "dense",
                    "n_negative_pivots": 0}
        else:
            name = choose_backend(backend)
            lam, V, sigma_used, op, tries, record = _sparse_symmetric(K, M, n_modes, sigma, name, tol,
                                                                      max_tries, settings, operator, ordering,
                                                                      null_vectors)
            info = {"method": "lanczos", "backend": op.factor.backend, "n_negative_pivots": op.n_negative,
                    "fill_ordering_reused": bool(getattr(op.factor, "ordering_reused", False)),
                    "factor_nnz": op.factor.factor_nnz, "factor_seconds": op.factor_seconds, **record,
                    "block_passes": op.n_passes, "operator_solves": op.n_solves}
    lam, V, residual = _normalised(K, M, lam, V, sigma_used)
    info.update({"shift": sigma_used, "shift_retries": tries, "max_relative_residual": checked_residual(residual),
                 "threads": threads, "seconds": time.perf_counter() - t0,
                 "sturm_check": "passed: no eigenvalue below the shift" if info["n_negative_pivots"] == 0
                 else "not available for this backend at this size"})
    return EigenSolution(lam, V, info)
