"""Craig-Bampton (CB) reduction of a substructure and assembly of substructures (full or CB).

Craig-Bampton reduction
-----------------------
The substructure's DOF are split into the boundary set b (the interface) and the interior set i. The
reduced coordinates are x = {u_b; q}: the boundary displacements and the amplitudes of the kept
fixed-interface modes (plus residual vectors), with

    {u_b; u_i} = T {u_b; q},   T = [[I, 0], [Psi_ib, Phi_iq]]

- constraint modes  Psi_ib = -K_ii^-1 K_ib  (static shape of the interior for a unit boundary motion; K_ii is
  factorized once and serves Psi, the residual vectors and the eigen solve),
- fixed-interface modes  K_ii Phi = M_ii Phi Omega^2,  mass-normalised Phi' M_ii Phi = I, kept up to a count
  (``n_modes``) and/or a frequency (``cutoff_hz``; how many lie below it from the inertia of
  K_ii - (2 pi cutoff_hz)^2 M_ii, :func:`modes_below`); above a few hundred interior DOF by Lanczos, on the
  symmetric standard form C_s y = Omega^-2 y, C_s = D^-1/2 L^-1 P' M_ii P L^-T D^-1/2, Phi = P L^-T D^-1/2 y
  of K_ii's factor P L D L' P' (PARDISO, 1 x 1 pivots), else by generalized shift-invert on K_ii's factor,
- residual vectors (modal truncation augmentation, ``residual_dofs``): the static interior response to a unit
  load at each named interior DOF, R = K_ii^-1 F_i, made M-orthogonal to the kept modes
  (R <- R - Phi Phi' M_ii R), then made M-orthonormal among themselves and K-diagonal by the small eigen
  problem (R' K_ii R) w = lambda (R' M_ii R) w. Vectors whose part outside the kept modes is below 1e-5 of
  their M-norm are dependent and dropped (reported). Their "frequencies" sqrt(lambda)/2pi are listed as
  Nastran lists its residual vectors.

Any matrix A (K, M, K^g, fluid matrices: ``extra_matrices``) is reduced with the same T:

    A_red = T' A T = [[A_bb + A_bi Psi + Psi' A_ib + Psi' A_ii Psi,  (A_bi + Psi' A_ii) Phi],
                      [Phi' (A_ib + A_ii Psi),                       Phi' A_ii Phi        ]]

For K this is the CB form: K_bb_red = K_bb + K_bi Psi (the Guyan stiffness), K_bq = (K_bi + Psi' K_ii) Phi = 0
(since K_ii Psi = -K_ib), K_qq = Omega^2 (diagonal); for M: M_qq = I, M_bq = (M_bi + Psi' M_ii) Phi.
Modal damping zeta (one per kept mode, or one number) gives B_red = [[0, 0], [0, diag(2 zeta omega)]].

Data recovery (OTMs)
--------------------
- displacements of output DOF:  u_o = DTM x,  DTM = T[o, :] (rows of [I 0] for boundary DOF,
  [Psi_ib Phi_iq] for interior DOF);
- accelerations:                a_o = ATM xdd,  ATM = DTM (T is constant, so accelerations transform as
  displacements);
- interface (boundary) forces. The b rows of the reduced equations of motion,
      T_b' (M T xdd + B T xd + K T x) = T_b' F,   T_b = [I; Psi_ib] (the b columns of T),
  read  M_bb_red u_b'' + M_bq q'' + K_bb_red u_b + K_bq q = F_b + Psi' F_i.
  F_b is the force the rest of the structure applies to the substructure at its boundary, so
      F_b = LTM_a xdd + LTM_d x - Psi' F_i,   LTM_a = [M_bb_red, M_bq],  LTM_d = [K_bb_red, K_bq] (K_bq = 0)
  (modal damping has no b rows). With no load on the interior (the usual payload case) F_b = LTM_a xdd +
  LTM_d x. Check: under a rigid acceleration u_b'' = X_b a (steady state, q'' = 0, K_bb_red X_b = 0) the
  resultant X_b' F_b = X_b' M_bb_red X_b a = (rigid-body mass) a, Newton's law for the substructure.

Assembly of substructures (full or CB) is :mod:`freefree.assembly`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .dofsets import DofTable, describe_dof
from .erd import rigid_body_vectors, stressed_rigid_motions, unrestrained_rigid_motion
from .errors import InputError, SolverError
from .factor import factorize
from .threads import sequential_openblas

TWO_PI = 2.0 * np.pi
DENSE_INTERIOR_MAX = 1200          # interior sets up to this size use LAPACK for the fixed-interface modes
STURM_ROUNDING = 1e-8             # an eigenvalue this close (relative) to a cutoff may be counted below it or not
RESIDUAL_DEPENDENCE_TOL = 1e-10    # squared relative M-norm left after orthogonalisation below which a residual vector is dropped
MODAL_GRID_BASE = 900_000_000
MODAL_GRID_STRIDE = 100_000


# ---- the CB model ------------------------------------------------------------------------------------
@dataclass
class CBModel:
    """A Craig-Bampton model in x = {u_b; q} (boundary DOF first, in ``boundary`` order, then q)."""

    K: np.ndarray                       # (nb+nq) square, CB form
    M: np.ndarray
    boundary: DofTable                  # b-set, in matrix order
    n_modes: int                        # fixed-interface normal modes kept
    n_residual: int                     # residual vectors (after the normal modes in q)
    eigenvalues: np.ndarray             # K_qq diagonal: Omega^2 of the modes, lambda of the residual vectors
    damping: np.ndarray | None = None   # zeta per q coordinate, or None
    extra: dict = field(default_factory=dict)      # name -> reduced matrix T' A T
    projected: dict = field(default_factory=dict)  # name -> T' B of an n-row matrix B (``columns``)
    rigid_q: np.ndarray | None = None               # nq x 6: X_q about the origin (module docstring), or None
    n_rigid_residual: int = 0                       # of the residual vectors: the missed rigid tilts (liquids)
    output_dofs: DofTable | None = None             # rows of the DTM/ATM
    dtm: np.ndarray | None = None                   # u_o = dtm x
    residual_dofs: list = field(default_factory=list)
    dropped_residual_dofs: list = field(default_factory=list)
    reference_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = ""

    @property
    def n_boundary(self) -> int:
        return self.boundary.size

    @property
    def n_q(self) -> int:
        return self.K.shape[0] - self.boundary.size

    @property
    def size(self) -> int:
        return self.K.shape[0]

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Fixed-interface frequencies of the q-set (normal modes, then residual vectors)."""
        lam = self.eigenvalues
        return np.sign(lam) * np.sqrt(np.abs(lam)) / TWO_PI

    @property
    def atm(self) -> np.ndarray | None:
        """Acceleration transformation: a_o = ATM xdd (equals the DTM for a CB model)."""
        return self.dtm

    @property
    def ltm_acceleration(self) -> np.ndarray:
        """[M_bb_red, M_bq]: interface force F_b = LTM_a xdd + LTM_d x (- Psi' F_i with interior loads)."""
        return self.M[:self.n_boundary]

    @property
    def ltm_displacement(self) -> np.ndarray:
        """[K_bb_red, K_bq] (K_bq = 0 in CB form)."""
        return self.K[:self.n_boundary]

    def damping_matrix(self) -> np.ndarray:
        """B_red = [[0, 0], [0, diag(2 zeta omega)]] (zeros when no damping was given)."""
        B = np.zeros_like(self.K)
        if self.damping is not None:
            nb = self.n_boundary
            omega = np.sqrt(np.maximum(self.eigenvalues, 0.0))
            B[nb:, nb:] = np.diag(2.0 * self.damping * omega)
        return B

    def interface_force(self, x: np.ndarray, xdd: np.ndarray) -> np.ndarray:
        """F_b = [M_bb M_bq] xdd + [K_bb 0] x for CB displacements x and accelerations xdd (columns)."""
        return self.ltm_acceleration @ xdd + self.ltm_displacement @ x

    def recover(self, x: np.ndarray) -> np.ndarray:
        """Physical displacements (or accelerations, from xdd) at ``output_dofs``."""
        if self.dtm is None:
            raise InputError("CB model: no data recovery matrix (the model was read, not reduced here)")
        return self.dtm @ x

    def modal_dofs(self, first_grid: int) -> DofTable:
        """A DofTable of the q-set: grid first_grid + j, component 0 (scalar point), at the reference point."""
        nq = self.n_q
        return DofTable(first_grid + np.arange(nq), np.zeros(nq, dtype=int),
                        np.tile(self.reference_point, (nq, 1)))

    def summary(self) -> dict:
        return {"name": self.name, "n_boundary": self.n_boundary, "n_modes": self.n_modes,
                "n_residual": self.n_residual, "n_rigid_residual": self.n_rigid_residual,
                "frequencies_hz": self.frequencies_hz.tolist(),
                "residual_dofs": [list(map(int, d)) for d in self.residual_dofs],
                "dropped_residual_dofs": [list(map(int, d)) for d in self.dropped_residual_dofs],
                "extra_matrices": sorted(self.extra)}


# ---- helpers -----------------------------------------------------------------------------------------
def _as_csr(A, name: str, n: int) -> sp.csr_matrix:
    shape = getattr(A, "shape", None)
    if shape is None or len(shape) != 2 or shape[0] != shape[1] or shape[0] != n:
        raise InputError(f"craig_bampton: {name} must be square with the DOF table's {n} rows, got {shape}")
    A = sp.csr_matrix(A, dtype=float)
    if not np.all(np.isfinite(A.data)):
        raise InputError(f"craig_bampton: {name} contains NaN or Inf")
    return A


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def _interior_factor(K_ii: sp.csr_matrix, backend):
    """The factor of K_ii, checked: a singular K_ii or one with negative pivots means the boundary does not
    restrain every rigid motion. With PARDISO an LDL' with 1 x 1 pivots, K_ii = P L D L' P', whose split
    solves give the fixed-interface modes' symmetric standard form (:func:`_sparse_fixed_interface_modes`)."""
    try:
        factor = factorize(K_ii.tocsc(), symmetric=True, backend=backend, diagonal_pivots=True)
    except SolverError as exc:
        raise InputError(f"craig_bampton: K_ii is singular ({exc}): the boundary set does not restrain "
                         "every rigid-body motion of the substructure") from None
    if factor.n_negative:
        raise InputError(f"craig_bampton: K_ii has {factor.n_negative} negative pivots: the boundary set does "
                         "not restrain every rigid-body motion (or K is not positive semi-definite)")
    return factor


def _sparse_fixed_interface_modes(K_ii: sp.csr_matrix, M_ii: sp.csr_matrix, factor, k: int):
    """The k lowest eigenpairs (lambda, phi) of K_ii phi = lambda M_ii phi by ARPACK's Lanczos, converged to
    machine precision (ARPACK's default tol): a reduction is kept and reused, and the same part reduced by
    another process must give the same CB model to round-off.

    With a factor K_ii = P L D L' P' whose pivots D are positive and diagonal (the split solves of
    PARDISO's LDL' with 1 x 1 pivots), the symmetric standard form

        C_s y = nu y,   C_s = D^-1/2 L^-1 P' M_ii P L^-T D^-1/2,   nu = 1 / lambda,   phi = P L^-T D^-1/2 y

    costs one M_ii product and one pass over the factor per Lanczos step; the generalized shift-invert mode
    (C = K_ii^-1 M_ii in the M_ii-inner product), used with any other factor, needs about three M_ii products
    per step for its inner products (on a wet tank's interior, where the liquid's mass couples the wetted
    wall, those cost more than the solve). A massless direction (nu = 0) is no mode and is dropped."""
    n_i = K_ii.shape[0]
    v0 = np.random.default_rng(7).standard_normal(n_i)
    with sequential_openblas():
        if getattr(factor, "split_solves", False):
            op = spla.LinearOperator((n_i, n_i), matvec=lambda y: factor.forward(M_ii @ factor.backward(y)),
                                     dtype=float)
            nu, Y = spla.eigsh(op, k=k, which="LA", v0=v0)
            keep = nu > 1e-300 * max(float(np.max(nu, initial=0.0)), 1.0)
            return 1.0 / nu[keep], np.asarray(factor.backward(Y[:, keep])).reshape(n_i, -1)
        opinv = spla.LinearOperator((n_i, n_i), matvec=lambda b: np.asarray(factor.solve(b)).ravel(),
                                    dtype=float)
        return spla.eigsh(K_ii, k=k, M=M_ii, sigma=0.0, OPinv=opinv, which="LM", v0=v0)


def _fixed_interface_modes(K_ii: sp.csr_matrix, M_ii: sp.csr_matrix, factor, n_modes, cutoff_hz, backend):
    """Lowest fixed-interface modes, mass-normalised, by count and/or cutoff."""
    n_i = K_ii.shape[0]
    limit = n_i if n_modes is None else int(n_modes)
    lam_cut = None if cutoff_hz is None else (TWO_PI * float(cutoff_hz)) ** 2
    if limit == 0 or n_i == 0:
        return np.zeros(0), np.zeros((n_i, 0))
    if n_i <= DENSE_INTERIOR_MAX:
        Kd, Md = K_ii.toarray(), M_ii.toarray()
        Kd, Md = 0.5 * (Kd + Kd.T), 0.5 * (Md + Md.T)
        # eigh(M, K): nu = 1/lambda, so the largest nu are the lowest modes; M may be singular
        try:
            nu, V = la.eigh(Md, Kd)
        except la.LinAlgError:
            raise InputError("craig_bampton: K_ii is not positive definite: the boundary set does not "
                             "restrain every rigid-body motion (or the model has a mechanism)") from None
        order = np.argsort(-nu)
        nu, V = nu[order], V[:, order]
        keep = nu > 1e-300 * max(abs(nu[0]), 1.0)
        lam, V = 1.0 / nu[keep], V[:, keep]
    else:
        below = None if lam_cut is None else modes_below(K_ii, M_ii, lam_cut, factor, backend)
        if below == 0:
            return np.zeros(0), np.zeros((n_i, 0))
        if below is not None:
            # the count below the cutoff, and a few more: a mode above the cutoff shows that none below is
            # missing (were the count off, the loop goes on as without one)
            k = min(limit, below + max(2, below // 20), n_i - 2)
        else:                            # a guess, doubled until a mode above the cutoff shows
            k = min(n_i - 2, limit if n_modes is not None else 20)
        while True:
            lam, V = _sparse_fixed_interface_modes(K_ii, M_ii, factor, k)
            order = np.argsort(lam)
            lam, V = lam[order], V[:, order]
            if lam_cut is None or k >= min(limit, n_i - 2) or (lam[-1] > lam_cut and (
                    below is None or np.count_nonzero(lam <= lam_cut * (1 + STURM_ROUNDING)) >= below)):
                break
            k = min(2 * k, n_i - 2, limit)
    sel = np.ones(lam.size, dtype=bool)
    if lam_cut is not None:
        sel &= lam <= lam_cut
    lam, V = lam[sel][:limit], V[:, sel][:, :limit]
    norms = np.sqrt(np.einsum("ij,ij->j", V, M_ii @ V))
    return lam, V / norms


def modes_below(K_ii: sp.csr_matrix, M_ii: sp.csr_matrix, lam_cut: float, factor, backend) -> int | None:
    """How many fixed-interface eigenvalues lie below lam_cut = (2 pi cutoff_hz)^2, by Sylvester's law of
    inertia: K_ii positive definite, the number of negative pivots of an LDL' of K_ii - lam_cut M_ii (the
    Sturm count; massless directions have infinite eigenvalues and count none). One factorization, on the
    fill ordering of K_ii's, tells the Lanczos run how many modes to compute, where asking for a guess and
    doubling it runs Lanczos again each time (1.7x to 1.9x the time on the shell campaign's tanks). None
    where the count is not known: the backend reports no inertia, or PARDISO perturbed a pivot. A cutoff
    within rounding of an eigenvalue may count it or not; the caller's Lanczos run asks for a few modes more
    and checks that it found as many below the cutoff as counted (a repeated eigenvalue Lanczos missed)."""
    try:
        shifted = factorize((K_ii - lam_cut * M_ii).tocsc(), symmetric=True, backend=backend,
                            reuse=getattr(factor, "fill_ordering", None))
    except SolverError:
        return None
    return shifted.n_negative


def _residual_vectors(F_i: np.ndarray, K_ii, M_ii, factor, Phi: np.ndarray):
    """Static residual vectors of loads F_i, M-orthogonal to Phi and to each other, K-diagonal.

    Modified Gram-Schmidt in the M inner product, one load at a time: a vector whose part outside the
    kept modes and the vectors already accepted has an M-norm below RESIDUAL_DEPENDENCE_TOL (relative to
    its own M-norm) is dependent and dropped. Returns (lambda, R, indices of the accepted loads)."""
    n_i = K_ii.shape[0]
    R = np.asarray(factor.solve(F_i)).reshape(n_i, -1)
    basis: list[np.ndarray] = []
    kept: list[int] = []
    for j in range(R.shape[1]):
        v = R[:, j].copy()
        norm0 = float(np.sqrt(abs(v @ (M_ii @ v))))
        if norm0 == 0.0:
            raise InputError("craig_bampton: a residual-vector load moves no mass (its static response is "
                             "massless); remove that DOF from residual_dofs")
        v /= norm0
        for _ in range(2):                       # twice is enough (Kahan-Parlett)
            if Phi.shape[1]:
                v -= Phi @ (Phi.T @ (M_ii @ v))
            for w in basis:
                v -= w * (w @ (M_ii @ v))
        nv = float(np.sqrt(abs(v @ (M_ii @ v))))
        if nv < RESIDUAL_DEPENDENCE_TOL ** 0.5:
            continue
        basis.append(v / nv)
        kept.append(j)
    if not basis:
        return np.zeros(0), np.zeros((n_i, 0)), np.zeros(0, dtype=int)
    B = np.column_stack(basis)
    kr = B.T @ (K_ii @ B)
    mr = B.T @ (M_ii @ B)
    lam, W = la.eigh(0.5 * (kr + kr.T), 0.5 * (mr + mr.T))
    return lam, B @ W, np.asarray(kept, dtype=int)


def craig_bampton(K, M, dofs: DofTable, boundary: Sequence[Sequence[int]], *, n_modes: int | None = None,
                  cutoff_hz: float | None = None, residual_dofs: Sequence[Sequence[int]] | None = None,
                  extra_matrices: Mapping[str, object] | None = None, damping=None,
                  residual_damping: float | None = None, output_dofs: Sequence[Sequence[int]] | None = None,
                  reference_point: Sequence[float] = (0.0, 0.0, 0.0), backend: str = "auto",
                  name: str = "", columns: Mapping[str, object] | None = None) -> CBModel:
    """Craig-Bampton reduction of (K, M) on the boundary DOF ``boundary`` (see the module docstring).

    ``n_modes`` and/or ``cutoff_hz`` choose the fixed-interface modes (neither: all of them).
    ``residual_dofs``: interior DOF with a unit load each, for residual vectors. ``extra_matrices``: other
    matrices (K^g per prestress case, fluid matrices) reduced with the same T. ``damping``: zeta, one number
    or one per kept normal mode; residual vectors get ``residual_damping`` (default: the number given, or 0).
    ``output_dofs``: DOF of the displacement/acceleration recovery matrix (default: every interior DOF).
    ``columns``: matrices B with the substructure's n rows and any number of columns, projected as
    T' B = [B_b + Psi_ib' B_i; Phi_iq' B_i] (``CBModel.projected``; e.g. the n-rows of an ERD-form matrix).

    The boundary must restrain every rigid motion that K leaves force-free: one it leaves free is a null
    vector of K_ii, refused with an :class:`InputError` that names it (:func:`freefree.erd.unrestrained_rigid_motion`,
    decided from the geometry, not from the sign round-off gives K_ii's last pivot).
    """
    n = dofs.size
    K = _as_csr(K, "stiffness", n)
    M = _as_csr(M, "mass", n)
    if not len(boundary):
        raise InputError("craig_bampton: the boundary set is empty; give the interface DOF [grid, component]")
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 0):
        raise InputError(f"craig_bampton: n_modes must be a non-negative integer, got {n_modes!r}")
    if cutoff_hz is not None and not (np.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise InputError(f"craig_bampton: cutoff_hz must be a positive number, got {cutoff_hz!r}")
    b = dofs.indices(boundary, what="craig_bampton boundary")
    i = np.setdiff1d(np.arange(n), b)
    nb, n_i = b.size, i.size
    free = unrestrained_rigid_motion(K, dofs, b, reference_point) if n_i else None
    if free is not None:
        point = list(map(float, reference_point))
        raise InputError(f"craig_bampton: the boundary set does not restrain the rigid-body motion {free} "
                         f"(components at the reference point {point}), so K_ii is singular: add boundary DOF "
                         "that move under it")
    K_ii, M_ii = K[i][:, i].tocsr(), M[i][:, i].tocsr()
    factor = _interior_factor(K_ii, backend) if n_i else None
    K_ib = K[i][:, b]
    Psi = -np.asarray(factor.solve(K_ib.toarray())).reshape(n_i, nb) if n_i else np.zeros((0, nb))
    lam, Phi = _fixed_interface_modes(K_ii, M_ii, factor, n_modes, cutoff_hz, backend) if n_i else \
        (np.zeros(0), np.zeros((0, 0)))
    n_norm = lam.size
    res_dofs = [tuple(map(int, d)) for d in (residual_dofs or [])]
    F_i = np.zeros((n_i, 0))
    if res_dofs:
        rows = dofs.indices(res_dofs, what="craig_bampton residual_dofs")
        pos = np.full(n, -1)
        pos[i] = np.arange(n_i)
        if np.any(pos[rows] < 0):
            d = res_dofs[int(np.flatnonzero(pos[rows] < 0)[0])]
            raise InputError(f"craig_bampton residual_dofs: {describe_dof(*d)} is a boundary DOF; loads at "
                             "the boundary are represented exactly by the constraint modes")
        F_i = np.zeros((n_i, rows.size))
        F_i[pos[rows], np.arange(rows.size)] = 1.0
    # a liquid: the rigid tilts of its surface, which the constraint modes relax, join q as residual vectors
    # (modal truncation augmentation) with the load ones, one block, so that T [X_b; X_q] is the rigid motion
    # however many modes are kept (dependent on the kept modes, as with all of them: dropped)
    missed, live = _missed_rigid_motions(K, dofs, b, i, Psi)
    loads = F_i if missed is None else np.hstack([F_i, K_ii @ missed[:, live]])
    dropped: list = []
    n_rigid_res = 0
    if loads.shape[1] and n_norm < n_i:
        lam_r, Rv, kept = _residual_vectors(loads, K_ii, M_ii, factor, Phi)
        dropped = [res_dofs[k] for k in range(len(res_dofs)) if k not in set(kept.tolist())]
        n_rigid_res = int(np.sum(kept >= F_i.shape[1]))
        lam, Phi = np.concatenate([lam, lam_r]), np.hstack([Phi, Rv])
    elif res_dofs:
        dropped = list(res_dofs)                 # every interior mode is kept: nothing is left to add
    n_res = lam.size - n_norm
    nq = lam.size

    def reduce(A: sp.csr_matrix) -> np.ndarray:
        A_bb = _dense(A[b][:, b])
        A_bi, A_ib, A_ii = A[b][:, i], A[i][:, b], A[i][:, i]
        A_ii_Psi = A_ii @ Psi
        bb = A_bb + _dense(A_bi @ Psi) + Psi.T @ _dense(A_ib) + Psi.T @ A_ii_Psi
        bq = _dense(A_bi @ Phi) + Psi.T @ _dense(A_ii @ Phi)
        qb = Phi.T @ (_dense(A_ib) + A_ii_Psi)
        qq = Phi.T @ _dense(A_ii @ Phi)
        return np.block([[bb, bq], [qb, qq]])

    Kr, Mr = reduce(K), reduce(M)
    Kr, Mr = 0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T)
    extra = {}
    for key, A in (extra_matrices or {}).items():
        extra[key] = reduce(_as_csr(A, f"extra_matrices[{key!r}]", n))
    rigid_q = None if missed is None or not Phi.shape[1] else \
        np.linalg.solve(Phi.T @ (M_ii @ Phi), (M_ii @ Phi).T @ missed)     # X_q (module docstring)
    projected = {}
    for key, B in (columns or {}).items():
        B = sp.csr_matrix(B, dtype=float)
        if B.shape[0] != n:
            raise InputError(f"craig_bampton: columns[{key!r}] has {B.shape[0]} rows, expected the DOF table's {n}")
        B_b, B_i = _dense(B[b]), _dense(B[i])
        projected[key] = np.vstack([B_b + Psi.T @ B_i, Phi.T @ B_i])
    zeta = None
    if damping is not None:
        z = np.asarray(damping, dtype=float).reshape(-1)
        if z.size == 1:
            zn = np.full(n_norm, float(z[0]))
        elif z.size >= n_norm:
            zn = z[:n_norm]
        else:
            raise InputError(f"craig_bampton: damping has {z.size} values for {n_norm} kept modes")
        zr = float(z[0]) if (residual_damping is None and z.size == 1) else float(residual_damping or 0.0)
        zeta = np.concatenate([zn, np.full(n_res, zr)])
    # data recovery of output DOF
    if output_dofs is None:
        out_rows = i
    else:
        out_rows = dofs.indices(output_dofs, what="craig_bampton output_dofs")
    pos_b = np.full(n, -1)
    pos_b[b] = np.arange(nb)
    pos_i = np.full(n, -1)
    pos_i[i] = np.arange(n_i)
    dtm = np.zeros((out_rows.size, nb + nq))
    for r, row in enumerate(out_rows):
        if pos_b[row] >= 0:
            dtm[r, pos_b[row]] = 1.0
        else:
            dtm[r, :nb] = Psi[pos_i[row]]
            dtm[r, nb:] = Phi[pos_i[row]]
    return CBModel(K=Kr, M=Mr, boundary=dofs.subset(b), n_modes=n_norm, n_residual=n_res,
                   eigenvalues=np.diag(Kr)[nb:].copy(), damping=zeta, extra=extra,
                   output_dofs=dofs.subset(out_rows), dtm=dtm, residual_dofs=res_dofs,
                   dropped_residual_dofs=dropped, projected=projected, rigid_q=rigid_q,
                   n_rigid_residual=n_rigid_res,
                   reference_point=np.asarray(reference_point, dtype=float).reshape(3), name=name)


def _missed_rigid_motions(K: sp.csr_matrix, dofs: DofTable, b: np.ndarray, i: np.ndarray,
                          Psi: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(X_i - Psi X_b about the origin, n_i x 6; the columns K does not leave force-free): what the
    constraint modes miss of the rigid motions on the interior. (None, None) for a structure (K X = 0, decided
    by :func:`freefree.erd.stressed_rigid_motions` from K X itself, which round-off in Psi cannot fool)."""
    if not i.size or not K.nnz:
        return None, None
    X = rigid_body_vectors(dofs, (0.0, 0.0, 0.0)).toarray()
    live = stressed_rigid_motions(K, X)
    if not np.any(live):
        return None, None
    return X[i] - Psi @ X[b], live


def cb_from_matrices(K, M, boundary: DofTable, *, reference_point=(0.0, 0.0, 0.0), name: str = "",
                     damping=None) -> CBModel:
    """A CB model read from elsewhere (e.g. Nastran EXTSEOUT KAA/MAA): boundary DOF first, then q."""
    K, M = _dense(K).astype(float), _dense(M).astype(float)
    nb = boundary.size
    if K.shape != M.shape or K.ndim != 2 or K.shape[0] != K.shape[1] or K.shape[0] < nb:
        raise InputError(f"CB model {name!r}: K {K.shape} and M {M.shape} must be square, equal and at "
                         f"least the {nb} boundary DOF in size")
    return CBModel(K=K, M=M, boundary=boundary, n_modes=K.shape[0] - nb, n_residual=0,
                   eigenvalues=np.diag(K)[nb:].copy(),
                   damping=None if damping is None else np.broadcast_to(
                       np.asarray(damping, float), (K.shape[0] - nb,)).copy(),
                   reference_point=np.asarray(reference_point, dtype=float).reshape(3), name=name)


__all__ = ["CBModel", "craig_bampton", "cb_from_matrices", "MODAL_GRID_BASE", "MODAL_GRID_STRIDE"]
