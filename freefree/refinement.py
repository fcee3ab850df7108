"""Newton refinement of a nonsymmetric ERD pencil's eigenpairs, with residuals in extended precision.

Why. A backward-stable solver in double precision returns the exact eigenvalues of a pencil within about
eps ||K|| of the stored one. To first order that moves lambda_i by y' dK x / (y' M x); with the left mode
taken as the right one (a follower pencil is nearly symmetric) the relative error is bounded by about

    |d lambda_i| / |lambda_i|  <~  eps kappa_i,   kappa_i = ||K||_inf ||x_i||^2 / (|lambda_i| |x_i^H M x_i|)   (1)

which is about lambda_max / lambda_i: on the 1,000-element follower beam (2,002 DOF) 1e-3 for its first
bending mode, so no double-precision solver can promise 1e-8 there.

How. Each mode whose bound (1) exceeds :data:`REFINE_ABOVE` is refined by Newton's method on

    F(x, lambda) = [(K - lambda M) x;  c' x - 1] = 0,   c = conj(x_0) / (x_0^H x_0)                   (2)

(Dongarra, Moler and Wilkinson's refinement, as :mod:`freefree.validation.refined_eigen` does in 40 digits),
each step solving the chord system

    J [dx; dlambda] = -F,   J = [[A, -M x_0], [c', 0]],   A = K - lambda_0 M                          (3)

by the bordered Schur solve of :mod:`freefree.shift_invert` (one LU of A_mm per mode: the solve's
factorization, or SuperLU's where that perturbs a pivot) and one scalar Schur complement for the last row,

    dx = u + dlambda w,   u = -A^-1 f,   w = A^-1 M x_0,   dlambda = -(g + c' u) / (c' w),           (4)

while F is evaluated in numpy's longdouble (64-bit mantissa on x86-64: eps 1.1e-19) and x and lambda are
kept in it. As in mixed-precision iterative refinement of a linear system, J's rounding only sets the rate
of convergence (about kappa(J) eps a step); the corrections shrink until they reach the noise of the
extended residual, the step that no longer shrinks is undone, and the worst-case error left is bound (1)
with the extended precision's eps for eps (``largest_bound_refined`` in the record). Measured on the
2,002-DOF beam against a 40-digit reference: the first bending eigenvalue goes from 4e-6 to 1e-11 to 2e-10
(the noise of the last steps), the worst case there being 6e-7, in three to five steps.

Not refined: complex eigenvalues (flutter; they keep the solver's values), rigid-body modes (|lambda| below
:data:`RIGID_RATIO` of the largest, where a relative error means nothing), and members of a cluster
(relative gap below :data:`CLUSTER_GAP`: J is singular at a multiple eigenvalue). A mode whose iteration
does not settle, or that would move further than double precision can be off (100 times its bound, at most
:data:`MAX_CHANGE`) or half-way to another eigenvalue, keeps its solver's pair; so do the modes left when
the time budget (in a job, as long as the solve itself took, at least a second) would be exceeded, since
each mode refined factorizes a matrix of the system's size. Where numpy's longdouble is plain double
(Windows, Apple silicon), nothing is refined and the record says so.

>>> import numpy as np
>>> from freefree.erd import Bordered
>>> K = Bordered(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.array([[2.0, 1.0], [0.0, 3.0]]))
>>> M = Bordered(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2))
>>> lam, X, rec = refined_modes(K, M, np.array([2.0 + 1e-9]), np.array([[1.0], [0.0]]), backend="dense",
...                             above=0.0)
>>> bool(abs(lam[0] - 2.0) < 1e-15), rec.refined
(True, 1)
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp

from .erd import Bordered
from .errors import SolverError
from .factor import FillOrdering, check_memory
from .shift_invert import BorderedShiftInvert

REFINE_ABOVE = 1e-9     # a mode whose bound (1) exceeds this relative error is refined
RIGID_RATIO = 1e-8      # |lambda| below this fraction of the largest |lambda|: a rigid-body mode, not refined
CLUSTER_GAP = 1e-6      # relative distance to the nearest other eigenvalue below which a mode is not refined
MAX_STEPS = 8
MAX_CHANGE = 1e-2       # a refined eigenvalue that moved further than this (relative) is another mode's: refused
SUPERLU_FILL = 3        # a SuperLU chord factor is taken to hold this many times the solve's factor (memory check)
EXTENDED = np.longdouble
EPS = float(np.finfo(float).eps)
EPS_EXTENDED = float(np.finfo(EXTENDED).eps)
HAS_EXTENDED = EPS_EXTENDED < EPS


@dataclass
class RefinementRecord:
    """What the refinement did (the ``refinement`` entry of a nonsymmetric solve's ``solver`` block)."""

    precision: str
    threshold: float = REFINE_ABOVE
    largest_bound: float = 0.0           # the largest bound (1) over the elastic modes
    candidates: int = 0                  # modes whose bound exceeded the threshold
    refined: int = 0
    skipped: dict[str, int] = field(default_factory=dict)      # reason -> modes
    steps: list[int] = field(default_factory=list)             # Newton steps of each refined mode
    largest_change: float = 0.0          # the largest relative change of a refined eigenvalue
    # the largest bound (1) of a refined mode with the extended precision's eps for eps: what the refinement
    # can promise (worst case; measured errors are far below it)
    largest_bound_refined: float = 0.0
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def _row_sums(B: Bordered) -> np.ndarray:
    """sum_j |B_ij| over each row of the whole matrix, from its blocks."""
    mr, mm = abs(B.mr), abs(B.mm)
    bottom = np.asarray(mr.sum(axis=1)).ravel() + np.asarray(mm.sum(axis=1)).ravel()
    top = np.abs(B.rr).sum(axis=1) + np.abs(B.rm).sum(axis=1)
    return np.concatenate([np.asarray(top).ravel(), bottom])


def error_bounds(K: Bordered, M: Bordered, lam: np.ndarray, X: np.ndarray) -> np.ndarray:
    """eps kappa_i of equation (1) for each mode (columns of X): the relative eigenvalue error double
    precision may leave."""
    knorm = float(np.max(_row_sums(K), initial=0.0))                  # ||K||_inf
    xmx = np.abs(np.einsum("ij,ij->j", X.conj(), M.matvec(X)))
    xx = np.sum(np.abs(X) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = EPS * knorm * xx / (np.abs(lam) * xmx)
    return np.where(np.isfinite(bound), bound, np.inf)


def _extended(B: Bordered):
    """The whole matrix in extended precision (its entries exactly: a double is a longdouble), CSR when
    its m-block is sparse; not kept."""
    if not B.is_sparse:
        return B.to_dense().astype(EXTENDED)
    blocks = [[sp.csr_matrix(B.rr), sp.csr_matrix(B.rm)], [sp.csr_matrix(B.mr), sp.csr_matrix(B.mm)]]
    return sp.bmat(blocks, format="csr").astype(EXTENDED)


def _why_not(i: int, lam: np.ndarray, x: np.ndarray) -> str | None:
    """Why mode i is not refined, or None."""
    scale = float(np.max(np.abs(lam)))
    if abs(lam[i]) <= RIGID_RATIO * scale:
        return "rigid-body mode"
    if abs(lam[i].imag) > 1e-12 * abs(lam[i]):
        return "complex eigenvalue"
    if _relative_gap(lam, i) <= CLUSTER_GAP:
        return "repeated or clustered eigenvalue"
    xr = _dephased(x)
    if np.linalg.norm(np.imag(xr)) > 1e-8 * np.linalg.norm(xr):
        return "complex mode of a real eigenvalue"
    return None


def _relative_gap(lam: np.ndarray, i: int) -> float:
    """The distance of eigenvalue i to the nearest other one, relative to |lambda_i| (inf when alone)."""
    others = np.delete(lam, i)
    return float(np.min(np.abs(others - lam[i]))) / abs(lam[i]) if others.size else np.inf


def _dephased(x: np.ndarray) -> np.ndarray:
    """The column x with its phase taken off at its largest entry (real there)."""
    k = int(np.argmax(np.abs(x)))
    return x * (np.conj(x[k]) / abs(x[k]))


def _real_mode(x: np.ndarray) -> np.ndarray:
    """A real eigenvector's column as real numbers."""
    return np.real(_dephased(x))


@dataclass
class _Pencil:
    """K and M of the solve, its factorization's backend and size, and K and M in extended precision (made
    at the first mode refined)."""

    K: Bordered
    M: Bordered
    backend: str
    ordering: FillOrdering | None
    factor_nnz: int
    Kx: "sp.csr_matrix | np.ndarray | None" = None
    Mx: "sp.csr_matrix | np.ndarray | None" = None

    def extended(self) -> tuple["sp.csr_matrix | np.ndarray", "sp.csr_matrix | np.ndarray"]:
        if self.Kx is None:
            nnz = sum(getattr(B.mm, "nnz", B.mm.size) + B.rm.size + B.mr.size for B in (self.K, self.M))
            check_memory(2 * 24 * nnz, "the extended-precision copies of K and M for the refinement")
            self.Kx, self.Mx = _extended(self.K), _extended(self.M)
        return self.Kx, self.Mx

    def chord(self, lam0: float) -> BorderedShiftInvert:
        """(K - lam0 M)^-1 by the solve's backend; where that perturbs a pivot (PARDISO perturbs those below
        1e-13 of the largest entry, which the low modes of a stiff model give at an eigenvalue: the follower
        beam), by SuperLU's LU (threshold partial pivoting, :class:`freefree.factor.SuperLUFactor`), its memory
        checked first."""
        def made(backend: str) -> BorderedShiftInvert:
            return BorderedShiftInvert(self.K, self.M, lam0, backend, symmetric=False, ordering=self.ordering,
                                       at_eigenvalue=True)
        try:
            return made(self.backend)
        except SolverError:
            if self.backend in ("dense", "superlu"):
                raise
        check_memory(SUPERLU_FILL * 12 * self.factor_nnz, "a SuperLU factor of the chord matrix K - lambda M")
        self.backend = "superlu"           # the next modes' chord matrices are as stiff: SuperLU at once
        return made("superlu")


def _newton(Kx, Mx, op: BorderedShiftInvert, M: Bordered, lam0: float, x0: np.ndarray, floor: float
            ) -> tuple[float, np.ndarray, int, bool]:
    """Equations (2) to (4) from (lam0, x0), until a correction stops shrinking (the noise of the extended
    residual: that step is undone) or reaches the extended precision's round-off. Returns the refined pair
    (rounded to double), the steps taken and whether it converged: its last correction below ``floor``
    (relative: what the extended precision can promise) or a hundredth of its first. ``Kx``, ``Mx``: the
    whole K and M in extended precision; ``op``: (K - lam0 M)^-1."""
    c = x0 / (x0 @ x0)
    w = op.solve(M.matvec(x0))
    cw = float(c @ w)
    if cw == 0.0 or not np.isfinite(cw):
        raise SolverError("the chord system of the refinement is singular")
    x, lam, cx = x0.astype(EXTENDED), EXTENDED(lam0), c.astype(EXTENDED)
    accepted: list[float] = []
    step = 0
    for step in range(1, MAX_STEPS + 1):
        f = Kx @ x - lam * (Mx @ x)
        g = cx @ x - 1
        u = -op.solve(np.asarray(f, dtype=float))
        dlam = -(float(g) + float(c @ u)) / cw
        size = abs(dlam) / abs(lam0)
        if not np.isfinite(size) or (accepted and size >= accepted[-1]):
            break                                  # not shrinking: the step is not taken
        x = x + (u + dlam * w).astype(EXTENDED)
        lam = lam + EXTENDED(dlam)
        accepted.append(size)
        if size <= 4 * EPS_EXTENDED:
            break
    converged = bool(accepted) and accepted[-1] <= max(floor, 1e-2 * accepted[0])
    return float(lam), np.asarray(x, dtype=float), step, converged


def _refined_pair(pencil: _Pencil, lam: np.ndarray, i: int, x0: np.ndarray, bound: float
                  ) -> tuple[float, np.ndarray, int] | str:
    """Mode i (its eigenvalue among ``lam``, its mode x0) refined: its eigenvalue, mode and the steps, or
    why it keeps the solver's pair. It may move at most as far as double precision can be off (100 times
    its bound, at most MAX_CHANGE) and less than half-way to the nearest other eigenvalue."""
    lam0 = float(lam[i].real)
    floor = max(4 * EPS_EXTENDED, bound * EPS_EXTENDED / EPS)
    try:
        new, x, steps, converged = _newton(*pencil.extended(), pencil.chord(lam0), pencil.M, lam0, x0, floor)
    except (SolverError, MemoryError):
        return "chord factorization failed"
    if not converged:
        return "not converged"
    change = abs(new - lam0) / abs(lam0)
    if change > min(max(100.0 * bound, 1e-6), MAX_CHANGE, 0.5 * _relative_gap(lam, i)):
        return "moved too far"
    return new, x, steps


def refined_modes(K: Bordered, M: Bordered, lam: np.ndarray, X: np.ndarray, *, backend: str,
                  ordering: FillOrdering | None = None, factor_nnz: int = 0, above: float = REFINE_ABOVE,
                  budget_seconds: float = np.inf) -> tuple[np.ndarray, np.ndarray, RefinementRecord]:
    """The eigenvalues and modes (columns of X, scaled as given: x^H M x kept) with each mode whose bound (1)
    exceeds ``above`` refined (module docstring), and the record of what was done. ``backend``: the
    factorization of the solve, tried first for the chord matrices (:meth:`_Pencil.chord`); ``ordering``: a
    fill ordering they may reuse; ``factor_nnz``: the solve's factor's size (the memory check of a SuperLU
    chord factor). The modes are taken by decreasing bound; a mode is started only when the time spent plus
    the longest mode so far (each one factorizes a matrix of the system's size) fits in ``budget_seconds``,
    else it keeps the solver's pair."""
    t0 = time.perf_counter()
    lam = np.array(lam, dtype=complex)
    X = np.array(X, dtype=complex)
    if not HAS_EXTENDED:
        return lam, X, RefinementRecord(precision="none: numpy's longdouble is double precision on this "
                                                  "platform, so the eigenvalues are the solver's", threshold=above)
    rec = RefinementRecord(precision=f"numpy longdouble ({np.finfo(EXTENDED).nmant + 1}-bit mantissa)",
                           threshold=above)
    if lam.size == 0:
        return lam, X, rec
    bounds = error_bounds(K, M, lam, X)
    elastic = np.isfinite(bounds) & (np.abs(lam) > RIGID_RATIO * np.max(np.abs(lam)))
    rec.largest_bound = float(np.max(bounds[elastic], initial=0.0))
    pencil = _Pencil(K, M, backend, ordering, int(factor_nnz))
    longest = 0.0
    for i in (int(i) for i in np.argsort(-bounds) if bounds[i] > above):
        rec.candidates += 1
        reason = _why_not(i, lam, X[:, i])
        if reason is None and time.perf_counter() - t0 + longest > budget_seconds:
            reason = "time budget spent"
        t_mode = time.perf_counter()
        got = reason if reason is not None else _refined_pair(pencil, lam, i, _real_mode(X[:, i]), float(bounds[i]))
        longest = max(longest, time.perf_counter() - t_mode)
        if isinstance(got, str):
            rec.skipped[got] = rec.skipped.get(got, 0) + 1
            continue
        new, x, steps = got
        scale = np.sqrt(abs(np.vdot(X[:, i], M.matvec(X[:, i]))) / abs(x @ M.matvec(x)))
        rec.largest_change = max(rec.largest_change, float(abs(new - lam[i].real) / abs(lam[i].real)))
        rec.largest_bound_refined = max(rec.largest_bound_refined, float(bounds[i]) * EPS_EXTENDED / EPS)
        lam[i], X[:, i] = new, x * scale
        rec.refined += 1
        rec.steps.append(steps)
    rec.seconds = time.perf_counter() - t0
    return lam, X, rec


__all__ = ["RefinementRecord", "error_bounds", "refined_modes", "REFINE_ABOVE", "HAS_EXTENDED"]
