"""Geometric stiffness K^g of the flat shell quads (:mod:`freefree.builders.shell`) from their membrane stress
resultants, and the resultants of a free-free static solve (the launcher's loads in flight).

Geometric stiffness (membrane prestress)
----------------------------------------
With N = [[N_xx, N_xy], [N_xy, N_yy]] the membrane stress resultants of an element (force per length, tension
positive, in the element's local frame e1, e2 of :func:`freefree.builders.shell.local_frame`), the initial
stresses work on the second-order Green-Lagrange membrane strain of the mid-surface, 1/2 u_,a . u_,b
(a, b = x, y), taken with all three displacement components u = (u, v, w):

    1/2 x' K^g x = 1/2 int N_ab u_,a . u_,b dA   ->   K^g_e = int G' N G dA  on each of u, v and w,

    G = [[N_1,x ... N_4,x], [N_1,y ... N_4,y]],  i.e.  K^g_ij = (int grad N_i' N grad N_j dA) I_3

for the nodes i, j (I_3 on the three translations, nothing on the rotations), integrated at the element's
2 x 2 Gauss points (the resultants may differ from point to point). The block is a multiple of I_3, so
T' K^g T with the element's T = diag(Lambda, ...) leaves it as it is: it is the same in the basic frame.
Equations read (K + K^g) u = f; tension stiffens, compression (N < 0) softens.

Why the in-plane components too, not only w (the flat plate's buckling matrix): the work of the initial
stresses in a rigid rotation theta (u = theta x r, u_,a = theta x e_a) is int N_ab (theta x e_a) .
(theta x e_b) dA, nonzero also for a rotation about the normal (through u, v); with all three components
K^g X_theta is exactly, node by node, theta x f^m_i, the membrane nodal forces f^m_i = int N_i,a N_ab e_b dA
rotated with the element. So K^g + K^cor of a follower pressure carried by membrane action does no work in
any rigid motion ((K^g + K^cor) X = 0), and K^g of a faceted (curved) wall does not depend on how the facets
are tilted (w of one facet is partly u, v of its neighbour). It is the usual initial-stress matrix of a
membrane. Left out (thin shells): the through-thickness terms (t^2 / 12) N on the rotations and the
prestress of the transverse shear forces. Where the walls bend, the nodal transverse-shear and drilling
forces f^s carry part of the load, and (K^g + K^cor) X_theta = -theta x f^s instead of zero (a pressurised
box of flat panels; tested). With the in-plane DOF free, a compressive N also softens the in-plane rigid
rotation (x' K^g x = int (N_xx + N_yy) dA): hold u, v for a plate-buckling problem.

Membrane resultants from the displacements
------------------------------------------
N = D_m eps at each Gauss point, eps = [u_,x, v_,y, u_,y + v_,x] of the local in-plane displacements (the
element's membrane B), D_m = E t / (1 - nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]]. Resultants
are arrays F x 4 x 3 ([N_xx, N_yy, N_xy] per element and Gauss point; Gauss point k = 2 i + j at
(xi, eta) = (g_i, g_j), g = -+1/sqrt(3), the order of the element's and of the pressure faces' loops). As
for any bilinear element, the resultants are most accurate at a quad's centre (the mean of its four); where
the strains vary along a quad the Gauss-point values scatter about that mean (on the tank wall, the Poisson
part of a hoop strain that grows with depth shows in N_zz).

Free-free static solve (inertia relief)
---------------------------------------
A launcher in flight is free: its external loads (thrust, pressures) are balanced by the d'Alembert forces of
its rigid-body acceleration. The load f is first made self-equilibrated, X' f_eq = 0 for the six rigid
motions X:

- with a ``support`` (the nodes where the thrust comes in): the forces on the support's translations of least
  norm with the opposite resultant, f_eq = f - X_s (X_s' X_s)^-1 X' f (X_s: X on those rows, zero
  elsewhere). The loads should contain the inertia loads already (:func:`freefree.builders.tank_wall.inertial_loads`);
  the support then carries the thrust that accelerates them;
- without: inertia relief proper, f_eq = f - M X (X' M X)^-1 X' f: the model's own d'Alembert forces of the
  rigid acceleration a = (X' M X)^-1 X' f balance f (give f the external forces only).

Then K u = f_eq is solved with the rigid motions removed by a minimal (statically determinate) support: six
translations on three far-apart nodes that fix the rigid motions and nothing else (a 3-2-1 support). Its
reactions are those that balance the load, zero for f_eq, so it does not stress the shell (the same u as
Lagrange multipliers on X' u = 0 would give, on a sparse symmetric factor of K without dense borders). The
rigid part X (X' X)^-1 X' u is then taken out of u; rigid motions have no membrane strain anyway. The result
does not depend on the point X is taken about.

Example: a square plate, 2 x 2 quads, under uniform N_xx = -1 N/m: K^g is symmetric and the rigid
translations are in its null space.

>>> import numpy as np
>>> from freefree.builders.shell_kg import ShellMesh, shell_geometric_stiffness
>>> x = np.linspace(0, 1, 3)
>>> nodes = np.array([[xi, yi, 0.0] for yi in x for xi in x])
>>> quads = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]])
>>> mesh = ShellMesh(nodes, quads, E=7e10, nu=0.3, t=0.001, rho=2700)
>>> KG = shell_geometric_stiffness(mesh, [-1.0, 0.0, 0.0]).toarray()
>>> ex = np.zeros(54); ex[0::6] = 1.0
>>> bool(np.allclose(KG, KG.T)), bool(np.abs(KG @ ex).max() < 1e-12)
(True, True)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from ..dofsets import DofTable
from ..erd import rigid_body_vectors
from ..errors import InputError
from ..factor import factorize
from ..quad import bilinear_shapes
from .common import StructuralModel
from .pressure import translation_dofs
from .shell import shell_mesh

_G2 = np.array([-1.0, 1.0]) / np.sqrt(3.0)
_GAUSS = [(a, b) for a in _G2 for b in _G2]           # k = 2 i + j, as in shell.element_matrices


@dataclass
class ShellMesh:
    """Flat shell quads on nodes (the input of :func:`freefree.builders.shell.shell_mesh`); node i has the
    model's DOF 6 i .. 6 i + 5. Quads counter-clockwise seen from outside (outward normals)."""

    nodes: np.ndarray
    quads: np.ndarray
    E: float
    nu: float
    t: float
    rho: float

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=float)
        self.quads = np.asarray(self.quads, dtype=np.int64)
        if self.nodes.ndim != 2 or self.nodes.shape[1] != 3:
            raise InputError(f"shell mesh: nodes must be n x 3, got shape {self.nodes.shape}")
        if self.quads.ndim != 2 or self.quads.shape[1] != 4:
            raise InputError(f"shell mesh: quads must be F x 4 node indices, got shape {self.quads.shape}")
        if self.quads.size and (self.quads.min() < 0 or self.quads.max() >= len(self.nodes)):
            raise InputError("shell mesh: a quad's node index is outside the node list")

    @property
    def n_dof(self) -> int:
        return 6 * len(self.nodes)

    def model(self, first_grid: int = 1) -> StructuralModel:
        """K and M (:func:`freefree.builders.shell.shell_mesh`), grids ``first_grid`` + node index."""
        return shell_mesh(self.nodes, self.quads, E=self.E, nu=self.nu, t=self.t, rho=self.rho,
                          first_grid=first_grid)

    def membrane_matrix(self) -> np.ndarray:
        """D_m = E t / (1 - nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]]."""
        nu = self.nu
        return self.E * self.t / (1 - nu * nu) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])


@dataclass
class QuadGeometry:
    """Per quad: the local frame ``frame`` (F x 3 x 3, rows e1 e2 e3), and at the 4 Gauss points the Cartesian
    shape-function derivatives ``grad`` (F x 4 x 2 x 4: [N_,x; N_,y] of the 4 nodes), the Jacobian
    determinants ``det`` (F x 4, dA = det dxi deta) and their positions ``points`` (F x 4 x 3, basic frame)."""

    frame: np.ndarray
    grad: np.ndarray
    det: np.ndarray
    points: np.ndarray


def quad_geometry(nodes: np.ndarray, quads: np.ndarray) -> QuadGeometry:
    """The local frames and Gauss-point geometry of flat quads, all elements at once (the frame and Gauss
    points of :func:`freefree.builders.shell.element_matrices`)."""
    P = np.asarray(nodes, dtype=float)[np.asarray(quads, dtype=np.int64)]          # F x 4 x 3
    e3 = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    n3 = np.linalg.norm(e3, axis=1)
    if np.any(n3 == 0):
        raise InputError(f"shell element {int(np.argmin(n3))}: degenerate quadrilateral (zero area)")
    e3 /= n3[:, None]
    e1 = P[:, 1] - P[:, 0]
    e1 -= np.sum(e1 * e3, axis=1)[:, None] * e3
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    frame = np.stack([e1, np.cross(e3, e1), e3], axis=1)
    X = np.einsum("fij,faj->fai", frame, P - P.mean(axis=1, keepdims=True))
    warp = np.abs(X[:, :, 2]).max(axis=1) > 1e-6 * np.abs(X[:, :, :2]).max(axis=(1, 2))
    if np.any(warp):
        raise InputError(f"shell element {int(np.flatnonzero(warp)[0])}: the four nodes are not in one plane "
                         "(warped quad)")
    xy = X[:, :, :2]
    grad = np.zeros((len(P), 4, 2, 4))
    det = np.zeros((len(P), 4))
    points = np.zeros((len(P), 4, 3))
    for k, (a, b) in enumerate(_GAUSS):
        N, Na, Nb = bilinear_shapes(a, b)
        J = np.stack([Na @ xy, Nb @ xy], axis=1)                     # F x 2 x 2: [[x_xi, y_xi], [x_eta, y_eta]]
        det[:, k] = np.linalg.det(J)
        grad[:, k] = np.linalg.solve(J, np.broadcast_to(np.vstack([Na, Nb]), (len(P), 2, 4)))
        points[:, k] = N @ P
    if np.any(det <= 0):
        raise InputError(f"shell element {int(np.flatnonzero((det <= 0).any(axis=1))[0])}: nodes not "
                         "counter-clockwise or the quad is not convex")
    return QuadGeometry(frame, grad, det, points)


def _resultant_field(resultants, n_quads: int) -> np.ndarray:
    """[N_xx, N_yy, N_xy] given once, per quad (F x 3) or per quad and Gauss point (F x 4 x 3) -> F x 4 x 3."""
    N = np.asarray(resultants, dtype=float)
    if N.shape == (3,):
        N = N[None, None, :]
    elif N.shape == (n_quads, 3):
        N = N[:, None, :]
    elif N.shape != (n_quads, 4, 3):
        raise InputError(f"shell resultants: expected [N_xx, N_yy, N_xy], one per quad ({n_quads} x 3) or one "
                         f"per quad and Gauss point ({n_quads} x 4 x 3), got shape {N.shape}")
    if not np.all(np.isfinite(N)):
        raise InputError("shell resultants: expected finite values")
    return np.broadcast_to(N, (n_quads, 4, 3))


def shell_geometric_stiffness(mesh: ShellMesh, resultants, *, geometry: QuadGeometry | None = None
                              ) -> sp.csr_matrix:
    """K^g (6 DOF per node, basic frame; the module docstring's equation) of the membrane stress resultants
    ``resultants`` = [N_xx, N_yy, N_xy] in each quad's local frame: one for all quads, one per quad (F x 3), or
    one per quad and Gauss point (F x 4 x 3, e.g. :func:`membrane_resultants`). Symmetric, linear in N."""
    g = geometry or quad_geometry(mesh.nodes, mesh.quads)
    N = _resultant_field(resultants, len(mesh.quads))
    S = np.empty(N.shape[:2] + (2, 2))
    S[..., 0, 0], S[..., 1, 1], S[..., 0, 1], S[..., 1, 0] = N[..., 0], N[..., 1], N[..., 2], N[..., 2]
    H = np.einsum("fk,fkia,fkij,fkjb->fab", g.det, g.grad, S, g.grad)          # F x 4 x 4
    dofs = translation_dofs(len(mesh.nodes))[mesh.quads]                          # F x 4 x 3
    rows = np.broadcast_to(dofs[:, :, None, :], (len(H), 4, 4, 3))
    cols = np.broadcast_to(dofs[:, None, :, :], (len(H), 4, 4, 3))
    vals = np.broadcast_to(H[..., None], (len(H), 4, 4, 3))
    KG = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(mesh.n_dof, mesh.n_dof))
    KG.eliminate_zeros()
    return KG


def membrane_resultants(mesh: ShellMesh, u: np.ndarray, *, geometry: QuadGeometry | None = None) -> np.ndarray:
    """N = D_m eps (F x 4 x 3: [N_xx, N_yy, N_xy] per quad and Gauss point, local frames) of the displacements
    ``u`` (6 per node, basic frame, the mesh's DOF order).

    >>> import numpy as np
    >>> mesh = ShellMesh(np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]],
    ...                  E=1e9, nu=0.0, t=0.01, rho=1.0)
    >>> u = np.zeros(24); u[6] = u[12] = 2e-3                # stretch along x: eps_xx = 1e-3
    >>> membrane_resultants(mesh, u)[0, 0].round(6).tolist()   # E t eps_xx
    [10000.0, 0.0, 0.0]
    """
    g = geometry or quad_geometry(mesh.nodes, mesh.quads)
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.size != mesh.n_dof:
        raise InputError(f"membrane_resultants: u has {u.size} values, the mesh {mesh.n_dof} DOF")
    ul = np.einsum("fij,faj->fai", g.frame, u.reshape(-1, 6)[mesh.quads, :3])    # F x 4 x 3 local (u, v, w)
    du = np.einsum("fkia,faj->fkij", g.grad, ul[:, :, :2])                       # F x 4 x [d/dx, d/dy] x [u, v]
    eps = np.stack([du[..., 0, 0], du[..., 1, 1], du[..., 1, 0] + du[..., 0, 1]], axis=-1)
    return eps @ mesh.membrane_matrix().T


def resultants_in_basic(mesh: ShellMesh, resultants, *, geometry: QuadGeometry | None = None) -> np.ndarray:
    """The resultants as 3 x 3 tensors in the basic frame (F x 4 x 3 x 3): sum_ab N_ab e_a e_b', so that
    d' N d is the resultant along a unit direction d in the quad's plane (e.g. N_zz of a vertical wall)."""
    g = geometry or quad_geometry(mesh.nodes, mesh.quads)
    N = _resultant_field(resultants, len(mesh.quads))
    S = np.empty(N.shape[:2] + (2, 2))
    S[..., 0, 0], S[..., 1, 1], S[..., 0, 1], S[..., 1, 0] = N[..., 0], N[..., 1], N[..., 2], N[..., 2]
    E2 = g.frame[:, :2, :]                                                         # F x 2 x 3
    return np.einsum("fai,fkab,fbj->fkij", E2, S, E2)


def _rigid_motions(mesh: ShellMesh) -> np.ndarray:
    nn = len(mesh.nodes)
    dofs = DofTable(np.repeat(np.arange(nn), 6), np.tile(np.arange(1, 7), nn), np.repeat(mesh.nodes, 6, axis=0))
    return rigid_body_vectors(dofs, mesh.nodes.mean(axis=0)).toarray()


def self_equilibrated(mesh: ShellMesh, f: np.ndarray, *, mass=None, support=None) -> np.ndarray:
    """f made self-equilibrated against the six rigid motions (module docstring): by reactions on the
    translations of the ``support`` nodes (node indices; at least three, not on one line), or else by the
    d'Alembert forces M X a of the rigid acceleration (``mass``: the model's M)."""
    f = np.asarray(f, dtype=float).reshape(-1)
    if f.size != mesh.n_dof:
        raise InputError(f"shell load: f has {f.size} values, the mesh {mesh.n_dof} DOF")
    X = _rigid_motions(mesh)
    R = X.T @ f
    if support is not None:
        rows = translation_dofs(len(mesh.nodes))[np.asarray(support, dtype=np.int64)].ravel()
        Xs = X[rows]
        G = Xs.T @ Xs
        if np.linalg.cond(G) > 1e12:
            raise InputError("shell load: the support nodes cannot carry a general load (fewer than three, or "
                             "all on one line)")
        out = f.copy()
        out[rows] -= Xs @ np.linalg.solve(G, R)
        return out
    if mass is None:
        raise InputError("shell load: give the support nodes or the mass matrix (inertia relief)")
    MX = np.asarray(mass @ X)
    return f - MX @ np.linalg.solve(X.T @ MX, R)


def isostatic_support(mesh: ShellMesh) -> np.ndarray:
    """Six translation DOF (indices in the mesh's 6-DOF layout) on three far-apart nodes that fix the six rigid
    motions and nothing more (a 3-2-1 support): node A farthest from the centroid, B farthest from A, C
    farthest from the line AB; of their nine translations the six that X (the rigid motions) is best
    conditioned on (QR with column pivoting)."""
    xyz = mesh.nodes
    a = int(np.argmax(np.linalg.norm(xyz - xyz.mean(axis=0), axis=1)))
    b = int(np.argmax(np.linalg.norm(xyz - xyz[a], axis=1)))
    d = (xyz[b] - xyz[a]) / np.linalg.norm(xyz[b] - xyz[a])
    c = int(np.argmax(np.linalg.norm(np.cross(xyz - xyz[a], d), axis=1)))
    rows = translation_dofs(len(xyz))[[a, b, c]].ravel()
    X = _rigid_motions(mesh)[rows]
    _, R, piv = la.qr(X.T, pivoting=True)
    if len({a, b, c}) < 3 or abs(R[5, 5]) < 1e-8 * abs(R[0, 0]):
        raise InputError("free-free static solve: the mesh's nodes are all on one line")
    return np.sort(rows[piv[:6]])


def free_free_static(mesh: ShellMesh, K, f: np.ndarray, *, rtol: float = 1e-9) -> np.ndarray:
    """u of K u = f for the free-free shell stiffness K and self-equilibrated loads f (X' f = 0; one load, or
    one per column), the rigid motions removed (X' u = 0); a load that is not balanced is refused.

    Solved on the isostatic support :func:`isostatic_support` (one sparse symmetric factorization; the
    support's reactions are zero for a balanced load, so it does not stress the shell), then the rigid part
    X (X' X)^-1 X' u is taken out of u."""
    f = np.asarray(f, dtype=float)
    F = f.reshape(f.shape[0], -1)
    if F.shape[0] != mesh.n_dof:
        raise InputError(f"free-free static solve: f has {F.shape[0]} rows, the mesh {mesh.n_dof} DOF")
    X = _rigid_motions(mesh)
    R = X.T @ F                                               # forces, and moments about the centroid
    size = np.linalg.norm(mesh.nodes - mesh.nodes.mean(axis=0), axis=1).max()
    scale = np.outer([1.0, 1.0, 1.0, size, size, size], np.abs(F).sum(axis=0))
    if np.any(np.abs(R) > rtol * np.maximum(scale, np.finfo(float).tiny)):
        raise InputError(f"free-free static solve: the load is not self-equilibrated (resultant "
                         f"{np.round(R[:, 0], 6).tolist()}); balance it first (self_equilibrated)")
    free = np.setdiff1d(np.arange(mesh.n_dof), isostatic_support(mesh))
    K = sp.csr_matrix(K)
    U = np.zeros_like(F)
    U[free] = factorize(K[free][:, free].tocsr(), symmetric=True).solve(F[free])
    U -= X @ np.linalg.solve(X.T @ X, X.T @ U)
    return U.reshape(f.shape)


@dataclass
class StaticResultants:
    """A free-free static solve: the balanced load ``load``, displacements ``u`` and membrane resultants
    ``resultants`` (F x 4 x 3, local frames) of a shell mesh."""

    load: np.ndarray
    u: np.ndarray
    resultants: np.ndarray


def static_resultants(mesh: ShellMesh, f: np.ndarray, *, model: StructuralModel | None = None, support=None,
                      geometry: QuadGeometry | None = None) -> StaticResultants:
    """Balance ``f`` (by the ``support`` nodes, or by inertia relief), solve the free-free shell and return
    its membrane resultants (module docstring). ``model``: the mesh's K and M if already assembled."""
    model = model or mesh.model()
    g = geometry or quad_geometry(mesh.nodes, mesh.quads)
    load = self_equilibrated(mesh, f, mass=model.mass, support=support)
    u = free_free_static(mesh, model.stiffness, load)
    return StaticResultants(load, u, membrane_resultants(mesh, u, geometry=g))


__all__ = ["ShellMesh", "QuadGeometry", "quad_geometry", "shell_geometric_stiffness", "membrane_resultants",
           "resultants_in_basic", "self_equilibrated", "isostatic_support", "free_free_static", "StaticResultants",
           "static_resultants"]
