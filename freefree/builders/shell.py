"""Flat quadrilateral shell elements (membrane + MITC4 plate bending) and a closed box of plates.

Element (4 nodes, 6 DOF each in the basic frame; flat: the 4 nodes in one plane)
--------------------------------------------------------------------------------
Local frame: e3 the normal (diagonals' cross product), e1 along node 1 -> 2 (orthogonalised), e2 = e3 x e1.
With (u, v, w) the local translations and (theta_x, theta_y, theta_z) the local rotations, a point at height
zeta above the mid-surface moves by theta x (zeta e3), i.e. u = zeta theta_y, v = -zeta theta_x:

- membrane (bilinear plane stress, 2 x 2 Gauss): eps = [u_x, v_y, u_y + v_x], D_m = E t / (1 - nu^2) [[1, nu, 0],
  [nu, 1, 0], [0, 0, (1 - nu) / 2]];
- bending: kappa = [theta_y,x, -theta_x,y, theta_y,y - theta_x,x], D_b = D_m t^2 / 12 (2 x 2 Gauss);
- transverse shear (MITC4, Bathe-Dvorkin): the covariant shear strains gamma_xi = x_xi . gamma and
  gamma_eta = x_eta . gamma, gamma = [w_x + theta_y, w_y - theta_x], are tied at the edge midpoints
  (gamma_xi at eta = -1, +1; gamma_eta at xi = -1, +1) and interpolated linearly, so the element does not
  lock in thin plates and has no spurious zero-energy modes; D_s = (5/6) G t;
- drilling: a penalty k_d (theta_z,i - omega)^2 per node with omega = (v_x - u_y) / 2 at the centre
  (k_d = 1e-3 G t A / 4): zero for every rigid motion, so a free mesh has exactly six zero-energy modes;
- consistent mass: rho t N N' on u, v, w and rho t^3 / 12 N N' on the three rotations.

Example
-------
>>> from freefree.builders.shell import shell_mesh
>>> import numpy as np
>>> nodes = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
>>> m = shell_mesh(nodes, np.array([[0, 1, 2, 3]]), E=7e10, nu=0.3, t=0.001, rho=2700)
>>> ex = np.zeros(24); ex[0::6] = 1.0                         # unit x translation of every node
>>> round(float(ex @ m.mass @ ex), 9)                            # rho t A
2.7
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from ..quad import bilinear_shapes
from ..formats.drawing import Drawing
from .common import StructuralModel

_G2 = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def local_frame(P: np.ndarray) -> np.ndarray:
    """3 x 3 rows e1, e2, e3 of a flat quad with corners P (4 x 3)."""
    e3 = np.cross(P[2] - P[0], P[3] - P[1])
    if np.linalg.norm(e3) == 0:
        raise InputError("shell element: degenerate quadrilateral (zero area)")
    e3 /= np.linalg.norm(e3)
    e1 = P[1] - P[0]
    e1 = e1 - (e1 @ e3) * e3
    e1 /= np.linalg.norm(e1)
    return np.vstack([e1, np.cross(e3, e1), e3])


def element_matrices(P: np.ndarray, E: float, nu: float, t: float, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, M), 24 x 24 in the basic frame, of the flat shell quad with corners P (4 x 3, counter-clockwise
    seen from its normal); DOF order per node: u_x u_y u_z theta_x theta_y theta_z."""
    Lam = local_frame(P)
    X = (P - P.mean(axis=0)) @ Lam.T
    if np.abs(X[:, 2]).max() > 1e-6 * np.abs(X[:, :2]).max():
        raise InputError("shell element: the four nodes are not in one plane (warped quad)")
    xy = X[:, :2]
    G = E / (2 * (1 + nu))
    Dm = E * t / (1 - nu * nu) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    Db = Dm * t * t / 12
    Ds = 5.0 / 6.0 * G * t
    # local DOF per node: u v w tx ty tz -> column 6 k + i
    u, v, w, tx, ty, tz = (np.arange(4) * 6 + i for i in range(6))
    K = np.zeros((24, 24))
    M = np.zeros((24, 24))
    area = 0.0

    def jac(a, b):
        _, Na, Nb = bilinear_shapes(a, b)
        J = np.array([Na @ xy, Nb @ xy])               # [[x_xi, y_xi], [x_eta, y_eta]]
        return J

    # MITC4 tying points: gamma_xi at A (0, -1), C (0, 1); gamma_eta at D (-1, 0), B (1, 0)
    def covariant_row(a, b, which):
        """Row (24) of the covariant shear strain gamma_xi (which = 0) or gamma_eta (1) at (a, b)."""
        N, Na, Nb = bilinear_shapes(a, b)
        J = jac(a, b)
        dN = Na if which == 0 else Nb
        row = np.zeros(24)
        row[w] = dN                                    # x_xi . grad w = w_xi
        # x_xi . [theta_y, -theta_x] (for which = 0; x_eta for 1)
        row[ty] += J[which, 0] * N
        row[tx] += -J[which, 1] * N
        return row

    gA, gC = covariant_row(0, -1, 0), covariant_row(0, 1, 0)
    gD, gB = covariant_row(-1, 0, 1), covariant_row(1, 0, 1)
    for a in _G2:
        for b in _G2:
            N, Na, Nb = bilinear_shapes(a, b)
            J = jac(a, b)
            det = np.linalg.det(J)
            if det <= 0:
                raise InputError("shell element: nodes not counter-clockwise or the quad is not convex")
            dxy = np.linalg.solve(J, np.vstack([Na, Nb]))     # (2, 4): N_x, N_y
            Nx, Ny = dxy
            Bm = np.zeros((3, 24))
            Bm[0, u], Bm[1, v], Bm[2, u], Bm[2, v] = Nx, Ny, Ny, Nx
            Bb = np.zeros((3, 24))
            Bb[0, ty], Bb[1, tx], Bb[2, ty], Bb[2, tx] = Nx, -Ny, Ny, -Nx
            g_cov = np.vstack([0.5 * (1 - b) * gA + 0.5 * (1 + b) * gC,
                               0.5 * (1 - a) * gD + 0.5 * (1 + a) * gB])
            Bs = np.linalg.solve(J, g_cov)                     # Cartesian [gamma_xz, gamma_yz]
            K += det * (Bm.T @ Dm @ Bm + Bb.T @ Db @ Bb + Ds * Bs.T @ Bs)
            NN = np.outer(N, N) * det
            for i in (u, v, w):
                M[np.ix_(i, i)] += rho * t * NN
            for i in (tx, ty, tz):
                M[np.ix_(i, i)] += rho * t ** 3 / 12 * NN
            area += det
    # drilling penalty against the in-plane rotation at the centre
    N0, Na0, Nb0 = bilinear_shapes(0.0, 0.0)
    Nx0, Ny0 = np.linalg.solve(jac(0.0, 0.0), np.vstack([Na0, Nb0]))
    omega = np.zeros(24)
    omega[v], omega[u] = 0.5 * Nx0, -0.5 * Ny0
    kd = 1e-3 * G * t * area / 4
    for k in range(4):
        r = -omega.copy()
        r[tz[k]] += 1.0
        K += kd * np.outer(r, r)
    T = np.kron(np.eye(8), Lam)                        # local = T basic
    return T.T @ K @ T, T.T @ M @ T


def shell_mesh(nodes: np.ndarray, quads: np.ndarray, *, E: float, nu: float, t: float, rho: float,
               first_grid: int = 1, grids: Sequence[int] | None = None) -> StructuralModel:
    """Assemble flat shell quads (``quads``: node indices, counter-clockwise seen from outside) on ``nodes``;
    grids ``first_grid`` + node index (or ``grids``), 6 DOF each in the basic frame."""
    nodes = np.asarray(nodes, dtype=float)
    quads = np.asarray(quads, dtype=np.int64)
    for name, val in (("E", E), ("t", t), ("rho", rho)):
        if not (np.isfinite(val) and val > 0):
            raise InputError(f"shell_mesh: {name} must be positive, got {val}")
    if not -1.0 < nu < 0.5:
        raise InputError(f"shell_mesh: Poisson's ratio must be in (-1, 0.5), got {nu}")
    nn = nodes.shape[0]
    rows, cols, kv, mv = [], [], [], []
    for q in quads:
        Ke, Me = element_matrices(nodes[q], E, nu, t, rho)
        dof = (q[:, None] * 6 + np.arange(6)[None, :]).ravel()
        rows.append(np.repeat(dof, 24)), cols.append(np.tile(dof, 24)), kv.append(Ke.ravel()), mv.append(Me.ravel())
    r, c = np.concatenate(rows), np.concatenate(cols)
    K = sp.csr_matrix((np.concatenate(kv), (r, c)), shape=(6 * nn, 6 * nn))
    M = sp.csr_matrix((np.concatenate(mv), (r, c)), shape=(6 * nn, 6 * nn))
    gids = first_grid + np.arange(nn) if grids is None else np.asarray(grids, dtype=np.int64)
    dofs = DofTable(np.repeat(gids, 6), np.tile(np.arange(1, 7), nn), np.repeat(nodes, 6, axis=0))
    return StructuralModel(dofs, (0.5 * (M + M.T)).tocsr(), (0.5 * (K + K.T)).tocsr(),
                           description=f"shell mesh, {quads.shape[0]} quads, t = {t}", drawing=Drawing.of(gids[quads]))


def plate_mesh(a: float, b: float, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and quads of a flat a x b plate in the x-y plane (corner at the origin), nx x ny quads; node
    i (ny + 1) + j at (x_i, y_j), normals along +z.

    >>> nodes, quads = plate_mesh(1.0, 0.5, 2, 1)
    >>> nodes.shape, quads.tolist()
    ((6, 3), [[0, 2, 3, 1], [2, 4, 5, 3]])
    """
    X, Y = np.meshgrid(np.linspace(0, a, nx + 1), np.linspace(0, b, ny + 1), indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(nx + 1, ny + 1)
    i, j = (v.ravel() for v in np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"))
    return nodes, np.column_stack([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]])


def box_shell_mesh(a: float, b: float, height: float, x: np.ndarray, y: np.ndarray, z: np.ndarray, *,
                   position: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (n x 3) and quads (F x 4, outward normals) of the closed box of :func:`box_shell`: the bottom and
    the lid on the x-y lines, the four sides on x-z and y-z; shared edge nodes are one node.

    >>> nodes, quads = box_shell_mesh(1.0, 1.0, 1.0, [-0.5, 0.5], [-0.5, 0.5], [0.0, 1.0])
    >>> nodes.shape, quads.shape                      # a cube with one quad per face
    ((8, 3), (6, 4))
    """
    x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
    for name, v, lo, hi in (("x", x, -a / 2, a / 2), ("y", y, -b / 2, b / 2), ("z", z, 0.0, height)):
        if v.size < 2 or np.any(np.diff(v) <= 0) or abs(v[0] - lo) > 1e-12 * (1 + abs(lo)) or \
                abs(v[-1] - hi) > 1e-12 * (1 + abs(hi)):
            raise InputError(f"box_shell: the {name} lines must increase from {lo} to {hi}")
    index: dict = {}
    pts: list = []

    def node(p):
        key = tuple(np.round(np.asarray(p) * 1e9).astype(np.int64))
        if key not in index:
            index[key] = len(pts)
            pts.append(p)
        return index[key]

    quads = []

    def panel(u_lines, v_lines, point, outward):
        for i in range(u_lines.size - 1):
            for j in range(v_lines.size - 1):
                q = [node(point(u_lines[i], v_lines[j])), node(point(u_lines[i + 1], v_lines[j])),
                     node(point(u_lines[i + 1], v_lines[j + 1])), node(point(u_lines[i], v_lines[j + 1]))]
                P = np.array([pts[k] for k in q])
                if np.cross(P[2] - P[0], P[3] - P[1]) @ outward < 0:
                    q = q[::-1]
                quads.append(q)

    panel(x, y, lambda p, q: (p, q, 0.0), np.array([0, 0, -1.0]))
    panel(x, y, lambda p, q: (p, q, height), np.array([0, 0, 1.0]))
    for s in (-1.0, 1.0):
        panel(x, z, lambda p, q, s=s: (p, s * b / 2, q), np.array([0, s, 0.0]))
        panel(y, z, lambda p, q, s=s: (s * a / 2, p, q), np.array([s, 0, 0.0]))
    return np.array(pts, dtype=float) + np.asarray(position, dtype=float), np.array(quads, dtype=np.int64)


def box_shell(a: float, b: float, height: float, x: np.ndarray, y: np.ndarray, z: np.ndarray, *, E: float,
              nu: float, t: float, rho: float, position: Sequence[float] = (0.0, 0.0, 0.0),
              first_grid: int = 1) -> StructuralModel:
    """A closed box of plates (bottom at ``position``, centred), meshed on the lines x (in -a/2..a/2), y and
    z levels (0..height): the bottom and the lid on x-y, the four sides on x-z and y-z. Shared edge nodes are
    one grid. Quads are oriented with outward normals (the mesh: :func:`box_shell_mesh`)."""
    nodes, quads = box_shell_mesh(a, b, height, x, y, z, position=position)
    return shell_mesh(nodes, quads, E=E, nu=nu, t=t, rho=rho, first_grid=first_grid)


__all__ = ["element_matrices", "shell_mesh", "box_shell", "box_shell_mesh", "plate_mesh", "local_frame"]
