"""Explicit rigid DOF (ERD): rigid-body vectors X_nr, rigid-body mass, ERD transformation (docs/method.md 3-4).

Absolute displacement = rigid motion of the ERD point + flexible motion relative to the rigid reference
frame (RRF):

    xbar_n = X_nr x_r + x_n,   T = [X_nr  I_nn],   q = {x_r; x_n}
    Mtilde = T' M T = [[X'MX, X'M], [MX, M]],   Ktilde = T' K T,   Ftilde = T' F

then the c-set rows/columns of x_n are deleted (x_c = 0), leaving the ERD system in q = {x_r; x_m}:

    Ktilde = [[K_rr, K_rm], [K_mr, K_mm]]

T is never formed: the blocks are X'KX (R x R), X'K (R x N), K X (N x R) and K itself, so a sparse
model keeps memory linear in nnz. The system is held as a :class:`Bordered` matrix: a dense border
of R rows and columns around the (sparse) m-set block.

Example: a rigid rotation about z of a point at x = 1 moves it by 1 in y.

>>> from freefree.dofsets import DofTable
>>> t = DofTable([1, 1], [2, 6], [[1, 0, 0], [1, 0, 0]])
>>> rigid_body_vectors(t, [0, 0, 0], [2, 6]).toarray().tolist()
[[1.0, 1.0], [0.0, 1.0]]
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from .dofsets import COMPONENT_NAMES, DofTable
from .errors import InputError

Matrix = "np.ndarray | sp.spmatrix"


def validate_components(components: Sequence[int]) -> tuple[int, ...]:
    comps = tuple(int(c) for c in components)
    if not comps:
        raise InputError("erd.components: at least one ERD component is needed")
    if len(set(comps)) != len(comps) or any(c < 1 or c > 6 for c in comps):
        raise InputError(f"erd.components: expected distinct components in 1..6, got {list(components)}")
    return comps


def rigid_transfer(point: Sequence[float], components: Sequence[int] = (1, 2, 3, 4, 5, 6)) -> np.ndarray:
    """S (6 x R): rigid-body vectors about ``point`` p from those about the origin, X(p) = X(0) S, for any
    coordinate whose rigid-body rows are linear in the motion (a CB model's modal coordinates):

        S = [[I, skew(p)], [0, I]] restricted to the columns of ``components``

    (a rotation theta about p is the same rotation about the origin plus the translation -theta x p)."""
    p = np.asarray(point, dtype=float).reshape(3)
    skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    S = np.eye(6)
    S[:3, 3:] = skew
    return S[:, [c - 1 for c in validate_components(components)]]


def rigid_body_vectors(dofs: DofTable, point: Sequence[float],
                       components: Sequence[int] = (1, 2, 3, 4, 5, 6)) -> sp.csr_matrix:
    """Geometric rigid-body vectors X_nr (N x R) about the ERD point p0 (docs/method.md section 3).

    For a DOF of a grid at p, r = p - p0: a unit translation j moves translation j by 1; a unit rotation
    theta moves the translations by theta x r,

        theta_x -> (0, -r_z, r_y),   theta_y -> (r_z, 0, -r_x),   theta_z -> (-r_y, r_x, 0),

    and the rotation component of the same axis by 1. Scalar points (component 0) have zero rows.
    """
    comps = validate_components(components)
    p0 = np.asarray(point, dtype=float).reshape(-1)
    if p0.size != 3 or not np.all(np.isfinite(p0)):
        raise InputError(f"erd.point: expected three finite coordinates, got {list(np.atleast_1d(point))}")
    r = dofs.xyz - p0
    c = dofs.component
    n = dofs.size
    rows, cols, vals = [], [], []
    for j, comp in enumerate(comps):
        if comp <= 3:                      # translation along axis comp
            sel = np.flatnonzero(c == comp)
            v = np.ones(sel.size)
        else:                              # rotation about axis a
            a = comp - 4
            e = np.zeros(3)
            e[a] = 1.0
            motion = np.cross(e, r)        # translation of each DOF's grid
            trans = np.flatnonzero((c >= 1) & (c <= 3))    # scalar points (0) do not move
            rot = np.flatnonzero(c == comp)
            sel = np.concatenate([trans, rot])
            v = np.concatenate([motion[trans, c[trans] - 1], np.ones(rot.size)])
        keep = v != 0.0
        rows.append(sel[keep])
        cols.append(np.full(int(keep.sum()), j))
        vals.append(v[keep])
    X = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, len(comps)))
    return X


@dataclass
class RigidBodyMass:
    """Rigid-body mass matrix X'MX about the ERD point and what it says about the body.

    ``mass`` is per translation direction present (x, y, z; None where that translation is not an ERD
    component); ``cg`` the centre of gravity relative to the ERD point (None per axis where it cannot be
    read from the chosen components); ``inertia_point`` / ``inertia_cg`` the 3x3 rotational inertia
    about the ERD point and about the c.g. (None unless all six components are present).
    """

    components: tuple[int, ...]
    matrix: np.ndarray
    mass: list[float | None]
    cg: list[float | None]
    inertia_point: np.ndarray | None
    inertia_cg: np.ndarray | None

    def to_dict(self) -> dict:
        return {
            "components": list(self.components),
            "matrix": self.matrix.tolist(),
            "mass": self.mass,
            "cg": self.cg,
            "inertia_about_point": None if self.inertia_point is None else self.inertia_point.tolist(),
            "inertia_about_cg": None if self.inertia_cg is None else self.inertia_cg.tolist(),
        }


def rigid_body_mass(M, X: sp.csr_matrix, components: Sequence[int]) -> RigidBodyMass:
    """X'MX (docs/method.md section 4) of an absolute-coordinate mass matrix, with mass, c.g. and inertia."""
    MX = M @ X
    rbm = X.T @ MX
    return rigid_body_mass_properties(rbm.toarray() if sp.issparse(rbm) else np.asarray(rbm), components)


def rigid_body_mass_properties(rbm: np.ndarray, components: Sequence[int]) -> RigidBodyMass:
    """Mass, c.g. and inertia read from the rigid-body mass matrix X'MX about the ERD point.

    The translation-rotation coupling is (X'MX)[t_j, rot_k] = m (e_k x r_cg)_j, so for example
    (X'MX)[y, theta_z] = m x_cg and (X'MX)[z, theta_y] = -m x_cg. The inertia about the c.g. is
    I_cg = I_p0 - m (|r_cg|^2 I - r_cg r_cg').
    An ERD component whose diagonal is zero has no mass: that is an error (the ERD system would have a
    massless rigid DOF).
    """
    comps = tuple(components)
    rbm = np.asarray(rbm, dtype=float)
    rbm = 0.5 * (rbm + rbm.T)
    scale = max(float(np.max(np.abs(np.diag(rbm)))), np.finfo(float).tiny)
    for j, comp in enumerate(comps):
        if rbm[j, j] <= 1e-12 * scale:
            raise InputError(f"erd.components: ERD component {comp} ({COMPONENT_NAMES[comp]}) has no mass "
                             f"(rigid-body mass {rbm[j, j]:.3g}); remove it from erd.components or add "
                             "mass that moves with it")
    pos = {c: j for j, c in enumerate(comps)}
    mass: list[float | None] = [float(rbm[pos[t], pos[t]]) if t in pos else None for t in (1, 2, 3)]
    cg: list[float | None] = [None, None, None]
    # MX[t_j, rot_k] = m * (e_k x r_cg)_j: e.g. (y, theta_z) -> m*x_cg, (z, theta_y) -> -m*x_cg
    pairs = {0: [(2, 6, 1.0), (3, 5, -1.0)], 1: [(3, 4, 1.0), (1, 6, -1.0)], 2: [(1, 5, 1.0), (2, 4, -1.0)]}
    for axis, options in pairs.items():
        for t, rcomp, sign in options:
            if t in pos and rcomp in pos:
                cg[axis] = float(sign * rbm[pos[t], pos[rcomp]] / rbm[pos[t], pos[t]])
                break
    inertia_point = inertia_cg = None
    if sorted(comps) == [1, 2, 3, 4, 5, 6]:
        order = [pos[c] for c in (1, 2, 3, 4, 5, 6)]
        full = rbm[np.ix_(order, order)]
        inertia_point = full[3:, 3:].copy()
        m = float(np.mean(np.diag(full[:3, :3])))
        r = np.array(cg, dtype=float)
        inertia_cg = inertia_point - m * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return RigidBodyMass(comps, rbm, mass, cg, inertia_point, inertia_cg)


# ---- bordered ERD matrices ------------------------------------------------------------------------
@dataclass
class Bordered:
    """An ERD-system matrix [[rr, rm], [mr, mm]] with a dense border (R rows/columns) and an m-block
    that is a scipy.sparse matrix or a dense array."""

    rr: np.ndarray
    rm: np.ndarray
    mr: np.ndarray
    mm: "np.ndarray | sp.spmatrix"
    # the whole matrix as one CSR, built at the first product with a single vector (the eigen solvers'
    # loops): one sparse pass instead of four products and a concatenation, a fifth faster at 20k DOF
    _whole: "sp.csr_matrix | None" = field(default=None, init=False, repr=False, compare=False)

    @property
    def n_r(self) -> int:
        return self.rr.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        n = self.rr.shape[0] + self.mm.shape[0]
        return n, n

    @property
    def is_sparse(self) -> bool:
        return sp.issparse(self.mm)

    def __add__(self, other: "Bordered") -> "Bordered":
        return Bordered(self.rr + other.rr, self.rm + other.rm, self.mr + other.mr, self.mm + other.mm)

    def __mul__(self, s: float) -> "Bordered":
        return Bordered(self.rr * s, self.rm * s, self.mr * s, self.mm * s)

    __rmul__ = __mul__

    def with_rr(self, rr: np.ndarray) -> "Bordered":
        return Bordered(np.array(rr, dtype=float), self.rm, self.mr, self.mm)

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """y = A x for a vector or a block of column vectors (a column-major block is copied to row-major
        first: scipy's sparse product on a column-major block is about ten times slower)."""
        R = self.n_r
        x = np.ascontiguousarray(x)
        if x.ndim == 1 and self.is_sparse:
            if self._whole is None:
                self._whole = sp.bmat([[sp.csr_matrix(self.rr), sp.csr_matrix(self.rm)],
                                       [sp.csr_matrix(self.mr), self.mm]], format="csr")
            return self._whole @ x
        xr, xm = x[:R], x[R:]
        top = self.rr @ xr + self.rm @ xm
        bottom = self.mr @ xr + self.mm @ xm
        return np.concatenate([np.asarray(top), np.asarray(bottom)])

    def to_dense(self) -> np.ndarray:
        mm = self.mm.toarray() if sp.issparse(self.mm) else np.asarray(self.mm)
        return np.block([[self.rr, self.rm], [self.mr, mm]])

    def asymmetry(self) -> float:
        """max |A - A'| / max |A| over the whole matrix (0 for a symmetric one)."""
        scale = max(np.abs(self.rr).max(initial=0), np.abs(self.rm).max(initial=0),
                    abs(self.mm).max() if sp.issparse(self.mm) else np.abs(self.mm).max(initial=0))
        if scale == 0:
            return 0.0
        d_mm = self.mm - self.mm.T
        mm_asym = abs(d_mm).max() if sp.issparse(d_mm) else np.abs(d_mm).max(initial=0)
        asym = max(np.abs(self.rr - self.rr.T).max(initial=0), np.abs(self.rm - self.mr.T).max(initial=0),
                   mm_asym)
        return float(asym / scale)


def erd_transform(A, X: sp.csr_matrix, m_rows: np.ndarray) -> Bordered:
    """T' A T with the c-set deleted (docs/method.md section 4), for a dense or sparse A in absolute form.

        A_rr = X'AX,  A_rm = (X'A)_m,  A_mr = (AX)_m,  A_mm = A[m, m]

    A nonsymmetric A (follower correction of an open structure) keeps X'A and AX separate.
    """
    AX = A @ X
    AX = AX.toarray() if sp.issparse(AX) else np.asarray(AX)
    XtA = (X.T @ A)
    XtA = XtA.toarray() if sp.issparse(XtA) else np.asarray(XtA)
    rr = np.asarray(X.T @ AX)
    if sp.issparse(A):
        A = A.tocsr()
        mm = A[m_rows][:, m_rows].tocsr()
    else:
        mm = np.asarray(A)[np.ix_(m_rows, m_rows)]
    return Bordered(rr, np.ascontiguousarray(XtA[:, m_rows]), np.ascontiguousarray(AX[m_rows, :]), mm)


def erd_form_addition(A, n_r: int, n: int, m_rows: np.ndarray, what: str) -> Bordered:
    """An (R+N)-square matrix already in ERD form (a fluid tool's output), ordered {x_r; x_n}, with the
    c-set deleted like the transformed matrices."""
    if A.shape != (n_r + n, n_r + n):
        raise InputError(f"{what}: an ERD-form matrix must be (R+N) square = {(n_r + n, n_r + n)} "
                         f"(R = {n_r} ERD components, N = {n} DOF), got {A.shape}")
    keep = np.concatenate([np.arange(n_r), n_r + np.asarray(m_rows)])
    if sp.issparse(A):
        sub = A.tocsr()[keep][:, keep]
        top = sub[:n_r].toarray()
        left = sub[:, :n_r].toarray()
        return Bordered(top[:, :n_r], top[:, n_r:], left[n_r:], sub[n_r:, n_r:].tocsr())
    sub = np.asarray(A)[np.ix_(keep, keep)]
    return Bordered(sub[:n_r, :n_r], sub[:n_r, n_r:], sub[n_r:, :n_r], sub[n_r:, n_r:])


def absolute_shapes(q: np.ndarray, X: sp.csr_matrix, m_rows: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """xbar = T q = X_nr x_r + x_n at the DOF ``rows`` (x_c = 0), for mode shapes q (R+M x k)."""
    R = X.shape[1]
    n = X.shape[0]
    xr = q[:R]
    xn_rows = np.zeros((rows.size,) + q.shape[1:], dtype=np.result_type(q.dtype, float))
    pos = np.full(n, -1, dtype=np.int64)
    pos[m_rows] = np.arange(m_rows.size)
    p = pos[rows]
    have = p >= 0
    xn_rows[have] = q[R + p[have]]
    return np.asarray(X[rows] @ xr) + xn_rows


# a rigid motion X_j is force-free when max|K X_j| <= RIGID_STIFFNESS_TOL max|K| max|X_j| (round-off of a
# structure's K X is about eps times that scale; a liquid's gravity stiffness, or a spring to ground, is far above)
RIGID_STIFFNESS_TOL = 1e-9
# a singular value of an orthonormal basis of rigid motions restricted to some DOF below this: those DOF do not
# see the motion (round-off is about 1e-16; a motion seen at one grid of a 10^5-grid part is above 1e-7)
UNSEEN_MOTION_TOL = 1e-10


def stressed_rigid_motions(K: sp.spmatrix, X: np.ndarray) -> np.ndarray:
    """For each column of X (rigid motions), whether K does not leave it force-free (see RIGID_STIFFNESS_TOL)."""
    KX = np.abs(np.asarray(K @ X)).max(axis=0, initial=0.0)
    k_max = float(np.abs(K.data).max(initial=0.0)) if sp.issparse(K) else float(np.abs(K).max(initial=0.0))
    return KX > RIGID_STIFFNESS_TOL * k_max * np.maximum(np.abs(X).max(axis=0, initial=0.0), 1e-300)


def _motion_terms(v: np.ndarray, components: Sequence[int]) -> str:
    """A combination of rigid motions, largest coefficient 1: "+1 x T1 -0.5 x R3"."""
    v = v / v[np.argmax(np.abs(v))]
    return " ".join(f"{v[j]:+.3g} x {COMPONENT_NAMES[c]}" for j, c in enumerate(components) if abs(v[j]) > 1e-9)


def free_rigid_motion(X: sp.csr_matrix, c_rows: np.ndarray, components: Sequence[int],
                      dofs: DofTable) -> str | None:
    """None if the c-set restrains every rigid motion (X_cr has rank R); else a description of the
    rigid motion it leaves free (a null vector of X_cr in terms of the ERD components)."""
    R = X.shape[1]
    Xc = X[c_rows].toarray() if c_rows.size else np.zeros((0, R))
    if Xc.shape[0] >= R:
        s = np.linalg.svd(Xc, compute_uv=False)
        if s.size and s[-1] > 1e-9 * max(s[0], 1.0):
            return None
    _, s, vt = np.linalg.svd(np.vstack([Xc, np.zeros((max(R - Xc.shape[0], 0), R))]))
    return _motion_terms(vt[-1], components)


def unrestrained_rigid_motion(K: sp.spmatrix, dofs: DofTable, fixed: np.ndarray,
                              point: Sequence[float] = (0.0, 0.0, 0.0)) -> str | None:
    """None if fixing the DOF rows ``fixed`` stops every rigid motion that K leaves force-free; else that
    motion, as rigid-body components about ``point`` (a Craig-Bampton boundary that leaves one free makes
    K_ii singular, whatever the sign round-off gives its last pivot).

    With X_f the force-free rigid motions that move the model (K X_f = 0, X_f != 0) and Q an orthonormal
    basis of their span (X_f = U S V', Q = U), a null vector c of Q_fixed is a motion v = Q c that vanishes
    on the fixed DOF and costs no strain energy: K_ii v_i = 0 on the other DOF."""
    X = rigid_body_vectors(dofs, point).toarray()
    cols = np.flatnonzero(~stressed_rigid_motions(K, X) & (np.abs(X).max(axis=0, initial=0.0) > 0))
    if not cols.size:
        return None
    U, s, Vt = np.linalg.svd(X[:, cols], full_matrices=False)
    keep = s > UNSEEN_MOTION_TOL * s[0]
    Qf = U[fixed][:, keep]
    r = int(keep.sum())
    s_fixed = np.linalg.svd(Qf, compute_uv=False) if Qf.shape[0] >= r else np.zeros(0)
    if s_fixed.size == r and s_fixed[-1] > UNSEEN_MOTION_TOL:
        return None
    c = np.linalg.svd(np.vstack([Qf, np.zeros((max(r - Qf.shape[0], 0), r))]))[2][-1]
    a = np.zeros(6)
    a[cols] = Vt[keep].T @ (c / s[keep])          # X_f a = Q c
    return _motion_terms(a, (1, 2, 3, 4, 5, 6))


