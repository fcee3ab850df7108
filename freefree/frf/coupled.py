"""The modal equations of :mod:`freefree.frf.modal` solved for the modal coordinates eta, uncoupled or coupled
by a viscous damping whose projection Phi' C Phi is not diagonal:

    (diag(lam_c) - w^2 I + i w (diag(c) + C_off)) eta = p,    lam_c = lambda (1 + i g)           (3)

Without C_off each row is equation (2) of :mod:`~freefree.frf.modal`. With it, the reference solve is one dense
complex nb x nb system per frequency (:func:`per_frequency`). :func:`coupled_solver` reduces (3) once instead:

1. Modes whose row and column of C_off are zero (below the coupling tolerance) are exactly uncoupled: (2).
2. The coupled elastic modes e in first-order form, z = [eta_e; i w eta_e]:

       (Mx + i w I) z = [0; x],   Mx = [[0, -I], [Lambda_e, C_ee]]   (2 ne x 2 ne),   eta_e = z[:ne]

   eigendecomposed once, Mx = V diag(mu) V^-1, so that A_ee(w)^-1 x = V_t diag(1 / (mu + i w)) V^-1 [0; x] with
   V_t = V[:ne]: per frequency a scaling and a matrix product.
3. The coupled rigid modes r (natural frequency below ``RIGID_HZ``) stay out of the eigendecomposition: their
   first-order block [[0, -1], [lambda, c]] with lambda ~ 0 and c ~ 0 is (nearly) defective, its eigenvectors
   nearly parallel (cond(V) ~ 1e7 and errors ~ 1e-6 on the shell launcher). They are solved by the Schur
   complement of the e block, nr x nr per frequency:

       S(w) eta_r = p_r - i w C_re A_ee^-1 p_e,   S(w) = A_rr(w) + w^2 C_re A_ee^-1 C_er,
       eta_e = A_ee^-1 (p_e - i w C_er eta_r),    A(w) = diag(lam_c) - w^2 I + i w C.

The reduction is checked against :func:`per_frequency` at three frequencies of the grid (its ends and the one
nearest a pole, min_k |mu_k + i w|); a relative difference above ``CHECK_TOL`` (ill-conditioned V) and a grid
of fewer frequencies than the eigendecomposition costs fall back to :func:`per_frequency` on the coupled modes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la

from ..errors import InputError
from .grid import TWO_PI

_COUPLED_ENTRIES = 1 << 22        # per-frequency solve: matrix entries per batch of frequencies (64 MiB)
_STATE_ENTRIES = 1 << 20          # state-space route: entries of 1 / (mu + i w) per batch of frequencies
RIGID_HZ = 1e-3                   # below this a mode is rigid (as freefree.analysis.EigenSettings.rigid_tol_hz)
# Largest accepted relative difference of the reduction from the dense solve at the check frequencies: on
# nearly defective cases the difference elsewhere on the grid was up to 10x that at them (60 random cases),
# so this keeps the whole grid within about 1e-9.
CHECK_TOL = 1e-10
# The state-space set-up (eigendecomposition, solves, check) costs about as many per-frequency solves of the
# coupled modes, real Mx (g = 0) and complex Mx (g != 0): measured 80 to 160 and 230 to 320 (OpenBLAS, one
# thread, 50 to 300 coupled modes; benchmarks/frf_modal.py prints it), a frequency's product after it 2 to 10 %
# of a solve. Shorter grids are solved per frequency.
EIGEN_COST_SOLVES = {False: 120, True: 300}
SOLVERS = ("auto", "state-space eigen", "per-frequency")


def singular_error(w: np.ndarray) -> InputError:
    """The error of a modal system that is singular at a frequency of the grid."""
    return InputError("frf.frequencies: the coupled modal equations are singular at a frequency of the grid "
                      f"({w.min() / TWO_PI:g}..{w.max() / TWO_PI:g} Hz), e.g. 0 Hz with rigid modes")


def uncoupled_coordinates(lam_c: np.ndarray, c: np.ndarray, p: np.ndarray, w: np.ndarray, *,
                          singular_raises: bool = False) -> np.ndarray:
    """eta_i = p_i / (lam_c_i - w^2 + i c_i w) (n x n_freq), equation (2), as p (Dr - i Di) / (Dr^2 + Di^2) in
    real arithmetic. Where the denominator is exactly zero (lambda = 0 at 0 Hz) the response is undefined:
    zero, or with ``singular_raises`` the error of a singular system (a coupled system has no such zero)."""
    Dr = lam_c.real[:, None] - (w * w)[None, :]
    Di = c[:, None] * w[None, :]
    if np.iscomplexobj(lam_c) and np.any(lam_c.imag):         # structural damping
        Di += lam_c.imag[:, None]
    den = Dr * Dr
    den += Di * Di
    zero = den == 0
    if np.any(zero):
        if singular_raises:
            raise singular_error(w[np.any(zero, axis=0)])
        den[zero] = np.inf
    np.divide(1.0, den, out=den)
    eta = np.empty(Dr.shape, dtype=complex)
    eta.real = Dr * den
    eta.imag = Di * den
    eta.imag *= -1.0
    eta *= p[:, None]
    return eta


def per_frequency(lam_c: np.ndarray, c: np.ndarray, C_off: np.ndarray, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """eta (n x n_freq) of (3) by one dense complex solve per frequency, batched over frequencies; C_off may
    hold a diagonal too (it adds to c). A system singular at a frequency of ``w`` is an InputError."""
    n = p.size
    eta = np.empty((n, w.size), dtype=complex)
    step = max(1, _COUPLED_ENTRIES // max(n * n, 1))
    idx = np.arange(n)
    for s in range(0, w.size, step):
        ws = w[s:s + step]
        A = (1j * ws)[:, None, None] * C_off[None, :, :]
        A[:, idx, idx] += lam_c[None, :] - (ws * ws)[:, None] + 1j * c[None, :] * ws[:, None]
        try:
            eta[:, s:s + step] = np.linalg.solve(A, np.broadcast_to(p, (ws.size, n))[..., None])[..., 0].T
        except np.linalg.LinAlgError:
            raise singular_error(ws) from None
    return eta


def coupled_modes(C_off: np.ndarray, drop: float) -> np.ndarray:
    """Mask of the modes coupled to another one: some entry of their row or column of C_off above ``drop``."""
    big = np.abs(C_off) > drop
    return big.any(axis=0) | big.any(axis=1)


@dataclass
class _StateSpace:
    """The reduction of steps 2 and 3 for the coupled modes (indices into the coupled block)."""

    mu: np.ndarray                 # eigenvalues of Mx (2 ne)
    Vt: np.ndarray                 # V[:ne] (ne x 2 ne)
    g: np.ndarray                  # V^-1 [0; p_e] (2 ne)
    Gc: np.ndarray                 # V^-1 [0; C_er] (2 ne x nr)
    U: np.ndarray                  # C_re V_t (nr x 2 ne)
    lam_r: np.ndarray              # lam_c, C (with its diagonal c) and p of the rigid ones
    C_rr: np.ndarray
    p_r: np.ndarray
    e: np.ndarray                  # elastic and rigid positions in the coupled block
    r: np.ndarray

    def coordinates(self, w: np.ndarray) -> np.ndarray | None:
        """eta of the coupled block (nc x n_freq), in frequency batches of ``_STATE_ENTRIES`` entries of
        1 / (mu + i w); None where the reduced system is singular at a frequency."""
        eta = np.empty((self.e.size + self.r.size, w.size), dtype=complex)
        step = max(1, _STATE_ENTRIES // max(self.mu.size, 1))
        for s in range(0, w.size, step):
            part = self._batch(w[s:s + step])
            if part is None:
                return None
            eta[:, s:s + step] = part
        return eta

    def _batch(self, w: np.ndarray) -> np.ndarray | None:
        D = self.mu[:, None] + 1j * w[None, :]
        if np.any(D == 0):
            return None
        np.divide(1.0, D, out=D)
        eta = np.empty((self.e.size + self.r.size, w.size), dtype=complex)
        Y = D * self.g[:, None]                                   # V^-1 [0; p_e] / (mu + i w)
        if self.r.size:
            nr = self.r.size
            # S(w) = A_rr(w) + w^2 sum_k U_ik Gc_kj / (mu_k + i w), as one product over k
            T = (self.U.T[:, :, None] * self.Gc[:, None, :]).reshape(-1, nr * nr)
            S = (D.T @ T).reshape(w.size, nr, nr) * (w * w)[:, None, None]
            S += (1j * w)[:, None, None] * self.C_rr[None, :, :]
            idx = np.arange(nr)
            S[:, idx, idx] += self.lam_r[None, :] - (w * w)[:, None]
            rhs = self.p_r[:, None] - 1j * w[None, :] * (self.U @ Y)
            try:
                eta_r = np.linalg.solve(S, rhs.T[..., None])[..., 0].T
            except np.linalg.LinAlgError:
                return None
            eta[self.r] = eta_r
            Y -= D * (self.Gc @ (1j * w[None, :] * eta_r))
        eta[self.e] = self.Vt @ Y
        return eta


def _state_space(lam_c: np.ndarray, C: np.ndarray, p: np.ndarray, rigid: np.ndarray) -> _StateSpace:
    """Eigendecomposition of Mx = [[0, -I], [Lambda_e, C_ee]] and V^-1 of the loads (solves, no inverse) for
    the coupled block (lam_c, C with its diagonal, p) whose ``rigid`` modes are handled by the Schur complement."""
    e, r = np.flatnonzero(~rigid), np.flatnonzero(rigid)
    ne = e.size
    Mx = np.zeros((2 * ne, 2 * ne), dtype=np.result_type(lam_c, C))
    Mx[:ne, ne:] = -np.eye(ne)
    Mx[ne:, :ne] = np.diag(lam_c[e])
    Mx[ne:, ne:] = C[np.ix_(e, e)]
    mu, V = la.eig(Mx, check_finite=False)
    B = np.zeros((2 * ne, 1 + r.size), dtype=complex)
    B[ne:, 0] = p[e]
    B[ne:, 1:] = C[np.ix_(e, r)]
    G = la.solve(V, B, check_finite=False)
    Vt = V[:ne]
    return _StateSpace(mu, Vt, G[:, 0], G[:, 1:], C[np.ix_(r, e)] @ Vt, lam_c[r], C[np.ix_(r, r)], p[r], e, r)


def _check_frequencies(mu: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The grid's ends and the frequency nearest a pole (smallest min_k |mu_k + i w|)."""
    near = int(np.argmin(np.abs(mu[:, None] + 1j * w[None, :]).min(axis=0)))
    return w[np.unique([0, w.size - 1, near])]


def _relative_difference(a: np.ndarray, ref: np.ndarray) -> float:
    """max over frequencies of max |a - ref| / max |ref| (0 where both are zero)."""
    num = np.abs(a - ref).max(axis=0)
    den = np.abs(ref).max(axis=0)
    return float(np.max(np.where(num == 0, 0.0, num / np.where(den == 0, np.finfo(float).tiny, den))))


@dataclass
class CoupledSolver:
    """Equation (3) for one set of modal terms: the uncoupled modes by (2), the coupled ones reduced
    (:class:`_StateSpace`) or per frequency. ``info`` says which ran and why."""

    lam_c: np.ndarray
    c: np.ndarray
    C_off: np.ndarray
    p: np.ndarray
    coupled: np.ndarray            # mask of the modes solved coupled
    reduced: _StateSpace | None = None
    info: dict = field(default_factory=dict)

    def _per_frequency(self, w: np.ndarray) -> np.ndarray:
        k = self.coupled
        return per_frequency(self.lam_c[k], self.c[k], self.C_off[np.ix_(k, k)], self.p[k], w)

    def coordinates(self, w: np.ndarray) -> np.ndarray:
        """eta (nb x n_freq) at circular frequencies ``w``; singular at one of them: an InputError."""
        k = self.coupled
        eta = np.empty((self.p.size, w.size), dtype=complex)
        eta[~k] = uncoupled_coordinates(self.lam_c[~k], self.c[~k], self.p[~k], w, singular_raises=True)
        if k.any():
            eta_c = None if self.reduced is None else self.reduced.coordinates(w)
            eta[k] = self._per_frequency(w) if eta_c is None else eta_c     # singular: raises there
        return eta


def coupled_solver(lam_c: np.ndarray, c: np.ndarray, C_off: np.ndarray, p: np.ndarray, w_grid: np.ndarray, *,
                   drop: float = 0.0, solver: str = "auto") -> CoupledSolver:
    """:class:`CoupledSolver` of (3) for the grid ``w_grid`` (rad/s). ``drop``: coupling entries up to this are
    zero when splitting off the uncoupled modes. ``solver``: "auto" (the state-space reduction when the grid has
    more frequencies than its cost in per-frequency solves, ``EIGEN_COST_SOLVES``), "state-space eigen" (always
    tried; still checked) or "per-frequency" (the dense solve, the reference)."""
    if solver not in SOLVERS:
        raise InputError(f"frf.coupled_solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
    lam_c = np.asarray(lam_c)
    k = coupled_modes(C_off, drop)
    rigid = np.sqrt(np.abs(lam_c[k])) < TWO_PI * RIGID_HZ
    out = CoupledSolver(lam_c, c, C_off, p, k)
    out.info = {"coupled_modes": int(k.sum()), "coupled_rigid_modes": int(rigid.sum())}
    complex_mx = bool(np.iscomplexobj(lam_c) and np.any(lam_c.imag != 0))
    reason = None
    if solver == "per-frequency":
        reason = "requested"
    elif not k.any():
        reason = "no coupled mode"
    elif rigid.all():
        reason = "no coupled elastic mode"
    elif w_grid.size == 0:
        reason = "no frequency"
    elif solver == "auto" and w_grid.size < EIGEN_COST_SOLVES[complex_mx]:
        reason = f"fewer frequencies than the eigendecomposition costs ({EIGEN_COST_SOLVES[complex_mx]})"
    if reason is None:
        lc = lam_c[k] if complex_mx else lam_c[k].real
        C = C_off[np.ix_(k, k)] + np.diag(c[k])
        reduced = _state_space(lc, C, p[k], rigid)
        w_check = _check_frequencies(reduced.mu, w_grid)
        got = reduced.coordinates(w_check)
        ref = out._per_frequency(w_check)           # singular at a grid frequency: the error of the dense solve
        diff = None if got is None else _relative_difference(got, ref)
        out.info["coupled_check_rel_diff"] = diff
        if diff is None:
            reason = "the state-space form is singular at a check frequency"
        elif diff <= CHECK_TOL:
            out.reduced = reduced
        else:
            reason = f"state-space check failed ({diff:.1e} > {CHECK_TOL:g}: ill-conditioned eigenvectors)"
    out.info["coupled_solver"] = "state-space eigen" if out.reduced is not None else "per-frequency"
    if reason is not None:
        out.info["coupled_solver_reason"] = reason
    return out
