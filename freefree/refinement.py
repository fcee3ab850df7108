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

by the bordered Schur solve of :mod:`freefree.shift_invert` (one LU of A_mm per mode, :func:`chord_backend`)
and one scalar Schur complement for the last row,

    dx = u + dlambda w,   u = -A^-1 f,   w = A^-1 M x_0,   dlambda = -(g + c' u) / (c' w),           (4)

while F is evaluated in numpy's longdouble (64-bit mantissa on x86-64: eps 1.1e-19) and x and lambda are
kept in it. As in mixed-precision iterative refinement of a linear system, J's rounding only sets the rate
of convergence (about kappa(J) eps a step), and the pair converges to the eigenpair of the stored pencil
within about kappa_i times the extended precision's eps: on the 2,002-DOF beam the first bending
eigenvalue goes from 4e-6 to 2e-10 of the exact one (40-digit reference), in three or four steps.

Not refined: complex eigenvalues (flutter; they keep the solver's values), rigid-body modes (|lambda| below
:data:`RIGID_RATIO` of the largest, where a relative error means nothing), and members of a cluster
(relative gap below :data:`CLUSTER_GAP`: J is singular at a multiple eigenvalue). A mode whose iteration
does not settle, or moves further than double precision can be off (100 times its bound, at most
:data:`MAX_CHANGE`), keeps its solver's pair; so do the modes left when the time budget (in a job, as long as
the solve itself took, at least a second) is spent, since each mode refined factorizes a matrix of the
system's size. Where numpy's longdouble is plain double (Windows, Apple
silicon), nothing is refined and the record says so.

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

from .erd import Bordered
from .errors import SolverError
from .factor import FillOrdering
from .shift_invert import BorderedShiftInvert

REFINE_ABOVE = 1e-9     # a mode whose bound (1) exceeds this relative error is refined
RIGID_RATIO = 1e-8      # |lambda| below this fraction of the largest |lambda|: a rigid-body mode, not refined
CLUSTER_GAP = 1e-6      # relative distance to the nearest other eigenvalue below which a mode is not refined
MAX_STEPS = 8
MAX_CHANGE = 1e-2       # a refined eigenvalue that moved further than this (relative) is another mode's: refused
EXTENDED = np.longdouble
HAS_EXTENDED = np.finfo(EXTENDED).eps < np.finfo(float).eps


@dataclass
class RefinementRecord:
    """What the refinement did (the ``refinement`` entry of a nonsymmetric solve's ``solver`` block)."""

    precision: str
    threshold: float = REFINE_ABOVE
    largest_bound: float = 0.0           # the largest bound (1) over the modes
    candidates: int = 0                  # modes whose bound exceeded the threshold
    refined: int = 0
    skipped: dict = field(default_factory=dict)      # reason -> modes
    steps: list = field(default_factory=list)        # Newton steps of each refined mode
    largest_change: float = 0.0          # the largest relative change of a refined eigenvalue
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def error_bounds(K: Bordered, M: Bordered, lam: np.ndarray, X: np.ndarray) -> np.ndarray:
    """eps kappa_i of equation (1) for each mode (columns of X): the relative eigenvalue error double
    precision may leave."""
    Kw = K.whole()
    knorm = float(np.max(np.asarray(abs(Kw).sum(axis=1)), initial=0.0))       # ||K||_inf
    xmx = np.abs(np.einsum("ij,ij->j", X.conj(), M.matvec(X)))
    xx = np.sum(np.abs(X) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.finfo(float).eps * knorm * xx / (np.abs(lam) * xmx)
    return np.where(np.isfinite(bound), bound, np.inf)


def chord_backend(backend: str) -> str:
    """The factorization of a chord matrix K - lambda_0 M: dense stays dense; a sparse one is SuperLU's LU
    with partial pivoting, since PARDISO perturbs the pivots that fall below 1e-13 of the largest entry,
    which the low modes of a stiff model do at an eigenvalue (measured on the follower beam)."""
    return "dense" if backend == "dense" else "superlu"


def _why_not(i: int, lam: np.ndarray, x: np.ndarray) -> str | None:
    """Why mode i is not refined, or None."""
    scale = float(np.max(np.abs(lam)))
    if abs(lam[i]) <= RIGID_RATIO * scale:
        return "rigid-body mode"
    if abs(lam[i].imag) > 1e-12 * abs(lam[i]):
        return "complex eigenvalue"
    others = np.delete(lam, i)
    if others.size and np.min(np.abs(others - lam[i])) <= CLUSTER_GAP * abs(lam[i]):
        return "repeated or clustered eigenvalue"
    k = int(np.argmax(np.abs(x)))
    xr = x * (np.conj(x[k]) / abs(x[k]))
    if np.linalg.norm(np.imag(xr)) > 1e-8 * np.linalg.norm(xr):
        return "complex mode of a real eigenvalue"
    return None


def _real_mode(x: np.ndarray) -> np.ndarray:
    """A real eigenvector's column as real numbers (its phase taken off at its largest entry)."""
    k = int(np.argmax(np.abs(x)))
    return np.real(x * (np.conj(x[k]) / abs(x[k])))


def _newton(Kx, Mx, op: BorderedShiftInvert, M: Bordered, lam0: float, x0: np.ndarray
            ) -> tuple[float, np.ndarray, int, bool]:
    """Equations (2) to (4) from (lam0, x0): the refined pair (extended precision, returned rounded), the
    steps taken and whether it converged (its last correction at the extended precision, or a hundredth of
    its first; a start already there needs none). ``Kx``, ``Mx``: the whole K and M in extended precision;
    ``op``: (K - lam0 M)^-1."""
    c = x0 / (x0 @ x0)
    w = op.solve(M.matvec(x0))
    cw = float(c @ w)
    if cw == 0.0 or not np.isfinite(cw):
        raise SolverError("the chord system of the refinement is singular")
    x, lam, cx = x0.astype(EXTENDED), EXTENDED(lam0), c.astype(EXTENDED)
    floor = 4 * float(np.finfo(EXTENDED).eps) * abs(lam0)
    sizes: list[float] = []
    for step in range(1, MAX_STEPS + 1):
        f = Kx @ x - lam * (Mx @ x)
        g = cx @ x - 1
        u = -op.solve(np.asarray(f, dtype=float))
        dlam = -(float(g) + float(c @ u)) / cw
        x = x + (u + dlam * w).astype(EXTENDED)
        lam = lam + EXTENDED(dlam)
        sizes.append(abs(dlam))
        if sizes[-1] <= floor or (step > 1 and sizes[-1] >= 0.5 * sizes[-2]):
            break       # converged, or at the noise floor of the extended residual
    converged = sizes[-1] <= floor or sizes[-1] <= 1e-2 * sizes[0] or sizes[0] <= 1e-13 * abs(lam0)
    return float(lam), np.asarray(x, dtype=float), step, bool(converged and np.isfinite(float(lam)))


@dataclass
class _Pencil:
    """K and M, and their whole matrices in extended precision (made at the first mode refined)."""

    K: Bordered
    M: Bordered
    backend: str
    ordering: FillOrdering | None
    Kx: object = None
    Mx: object = None

    def extended(self):
        if self.Kx is None:
            self.Kx, self.Mx = self.K.whole().astype(EXTENDED), self.M.whole().astype(EXTENDED)
        return self.Kx, self.Mx


def _refined_pair(pencil: _Pencil, lam0: float, x0: np.ndarray, bound: float
                  ) -> tuple[float, np.ndarray, int] | str:
    """Mode (lam0, x0) refined (its eigenvalue, mode and the steps), or why it is kept as it is."""
    try:
        op = BorderedShiftInvert(pencil.K, pencil.M, lam0, chord_backend(pencil.backend), symmetric=False,
                                 ordering=pencil.ordering, at_eigenvalue=True)
        new, x, steps, converged = _newton(*pencil.extended(), op, pencil.M, lam0, x0)
    except (SolverError, MemoryError):
        return "chord system singular or too large"
    change = abs(new - lam0) / abs(lam0)
    if not converged or change > min(max(100.0 * bound, 1e-6), MAX_CHANGE):
        return "not converged"             # or moved further than double precision can be off
    return new, x, steps


def refined_modes(K: Bordered, M: Bordered, lam: np.ndarray, X: np.ndarray, *, backend: str,
                  ordering: FillOrdering | None = None, above: float = REFINE_ABOVE,
                  budget_seconds: float = np.inf) -> tuple[np.ndarray, np.ndarray, RefinementRecord]:
    """The eigenvalues and modes (columns of X, scaled as given: x^H M x kept) with each mode whose bound (1)
    exceeds ``above`` refined (module docstring), and the record of what was done. ``backend``: the
    factorization of the solve (:func:`chord_backend` picks the chord matrices'); ``ordering``: a fill
    ordering they may reuse. The modes are taken by decreasing bound, and once ``budget_seconds`` are spent
    (each one factorizes a matrix of the system's size) the rest keep the solver's pairs."""
    t0 = time.perf_counter()
    lam = np.array(lam, dtype=complex)
    X = np.array(X, dtype=complex)
    if not HAS_EXTENDED:
        return lam, X, RefinementRecord(precision="none: numpy's longdouble is double precision on this "
                                                  "platform, so the eigenvalues are the solver's")
    rec = RefinementRecord(precision=f"numpy longdouble ({np.finfo(EXTENDED).nmant + 1}-bit mantissa)")
    if lam.size == 0:
        return lam, X, rec
    bounds = error_bounds(K, M, lam, X)
    finite = bounds[np.isfinite(bounds) & (np.abs(lam) > RIGID_RATIO * np.max(np.abs(lam)))]
    rec.largest_bound = float(np.max(finite, initial=0.0))
    pencil = _Pencil(K, M, backend, ordering)
    candidates = [int(i) for i in np.argsort(-bounds) if bounds[i] > above]
    for i in candidates:
        rec.candidates += 1
        reason = _why_not(i, lam, X[:, i])
        if reason is None and time.perf_counter() - t0 > budget_seconds:
            reason = "time budget spent"
        got = reason if reason is not None else _refined_pair(pencil, float(lam[i].real), _real_mode(X[:, i]),
                                                             float(bounds[i]))
        if isinstance(got, str):
            rec.skipped[got] = rec.skipped.get(got, 0) + 1
            continue
        new, x, steps = got
        scale = np.sqrt(abs(np.vdot(X[:, i], M.matvec(X[:, i]))) / abs(x @ M.matvec(x)))
        rec.largest_change = max(rec.largest_change, abs(new - lam[i].real) / abs(lam[i].real))
        lam[i], X[:, i] = new, x * scale
        rec.refined += 1
        rec.steps.append(steps)
    rec.seconds = time.perf_counter() - t0
    return lam, X, rec


__all__ = ["RefinementRecord", "error_bounds", "refined_modes", "REFINE_ABOVE", "HAS_EXTENDED"]
