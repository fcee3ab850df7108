"""The potential-flow elements of the liquid: input checks, the box and cylinder meshes (graded, finest at the
free surface), trilinear hexahedra (Laplacian, boundary faces and their quadrature), rigid-motion columns,
the rotation gravity stiffness K_rot and the condensation F' H^+ F of the interior potentials.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve

from ..errors import InputError
from ..quad import bilinear_shapes

_E_Z = np.array([0.0, 0.0, 1.0])


# ---- input checks -------------------------------------------------------------------------------
def _positive(name: str, value, who: str = "rigid_tank_liquid") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{who}: {name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{who}: {name} must be positive and finite, got {value!r}")
    return v


def _integer(name: str, value, minimum: int, who: str = "rigid_tank_liquid") -> int:
    try:
        ok = int(value) == value and not isinstance(value, bool)
    except (TypeError, ValueError):
        ok = False
    if not ok or int(value) < minimum:
        raise InputError(f"{who}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _point(name: str, value, who: str = "rigid_tank_liquid", size: int = 3) -> np.ndarray:
    words = {2: "two", 3: "three"}[size]
    try:
        p = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{who}: {name} must be {words} numbers, got {value!r}") from None
    if p.size != size or not np.all(np.isfinite(p)):
        raise InputError(f"{who}: {name} must be {words} finite numbers, got {value!r}")
    return p


# ---- meshes ---------------------------------------------------------------------------------------
Z_GROWTH = 1.25          # the vertical mesh's layers grow by this downwards from the free surface ...
Z_MAX_FACTOR = 3.0       # ... to at most this many times the surface layer


def _z_levels(h: float, dz_top: float, ratio: float = Z_GROWTH, dz_max_factor: float = Z_MAX_FACTOR) -> np.ndarray:
    """Node heights 0..h, finest (dz_top) at the free surface, growing by ``ratio`` downwards."""
    steps = []
    total, dz = 0.0, dz_top
    while total + dz < h * (1 - 1e-9):
        steps.append(dz)
        total += dz
        dz = min(dz * ratio, dz_top * dz_max_factor)
    if steps and h - total < 0.5 * steps[-1]:
        steps[-1] += h - total       # merge a sliver into the last layer
    else:
        steps.append(h - total)
    depth = np.concatenate([[0.0], np.cumsum(steps)])      # below the surface
    z = np.sort(h - depth)
    z[0], z[-1] = 0.0, h
    return z


def box_mesh_lines(a: float, b: float, h: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The liquid mesh's x and y lines (centred) and z levels (0..h, graded, finest at the surface) of a box
    tank with ``n`` elements across the smaller side: a wall mesh for coupling (3) uses the same lines."""
    nx = max(2, int(round(n * a / min(a, b))))
    ny = max(2, int(round(n * b / min(a, b))))
    x = np.linspace(-a / 2, a / 2, nx + 1)
    y = np.linspace(-b / 2, b / 2, ny + 1)
    return x, y, _z_levels(h, 0.5 * min(a / nx, b / ny))


def _box_mesh(a: float, b: float, h: float, n: int):
    x, y, z = box_mesh_lines(a, b, h, n)
    nx, ny, nz = x.size - 1, y.size - 1, z.size - 1
    X, Y = np.meshgrid(x, y, indexing="ij")
    m = (nx + 1) * (ny + 1)
    nodes = np.vstack([np.column_stack([X.ravel(), Y.ravel(), np.full(m, zk)]) for zk in z])   # level-major
    idx = np.transpose(np.arange(nodes.shape[0]).reshape(nz + 1, nx + 1, ny + 1), (1, 2, 0))
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    hexes = np.column_stack([idx[i, j, k], idx[i + 1, j, k], idx[i + 1, j + 1, k], idx[i, j + 1, k],
                             idx[i, j, k + 1], idx[i + 1, j, k + 1], idx[i + 1, j + 1, k + 1],
                             idx[i, j + 1, k + 1]])
    return nodes, hexes, m


def _cylinder_mesh(radius: float, h: float, n: int):
    """Polar mesh: n radial elements, 4n sectors (at least 16); the axis elements are collapsed hexahedra.
    The wall polygon's radius is chosen so that its area is pi R^2 (the liquid's mass is exact)."""
    nt = max(16, 4 * n)
    scale = np.sqrt(2 * np.pi / (nt * np.sin(2 * np.pi / nt)))
    r = radius * scale * np.arange(n + 1) / n
    th = 2 * np.pi * np.arange(nt) / nt
    z = _z_levels(h, 0.5 * radius / n)
    nz = z.size - 1
    per_level = 1 + n * nt
    level = [np.zeros((1, 2))]
    for ri in r[1:]:
        level.append(np.column_stack([ri * np.cos(th), ri * np.sin(th)]))
    level = np.vstack(level)
    nodes = np.vstack([np.column_stack([level, np.full(per_level, zk)]) for zk in z])

    def node(ir, it, k):
        ir, it, k = np.asarray(ir), np.asarray(it) % nt, np.asarray(k)
        return np.where(ir == 0, 0, 1 + (ir - 1) * nt + it) + k * per_level

    ir, it, k = np.meshgrid(np.arange(n), np.arange(nt), np.arange(nz), indexing="ij")
    ir, it, k = ir.ravel(), it.ravel(), k.ravel()
    hexes = np.column_stack([node(ir, it, k), node(ir + 1, it, k), node(ir + 1, it + 1, k), node(ir, it + 1, k),
                             node(ir, it, k + 1), node(ir + 1, it, k + 1), node(ir + 1, it + 1, k + 1),
                             node(ir, it + 1, k + 1)])
    return nodes, hexes, per_level


# ---- finite elements ------------------------------------------------------------------------------
_HEX_SIGNS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                       [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)
_HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def _gauss2():
    g = 1.0 / np.sqrt(3.0)
    return np.array([-g, g]), np.array([1.0, 1.0])


def _laplacian(nodes: np.ndarray, hexes: np.ndarray) -> sp.csr_matrix:
    """H = sum_e int grad N grad N' dV, trilinear hexahedra, 2x2x2 Gauss (collapsed ones allowed)."""
    Xe = nodes[hexes]                                  # (ne, 8, 3)
    g, w = _gauss2()
    He = np.zeros((hexes.shape[0], 8, 8))
    for a, wa in zip(g, w):
        for b, wb in zip(g, w):
            for c, wc in zip(g, w):
                p = np.array([a, b, c])
                terms = 1 + _HEX_SIGNS * p                             # (8, 3)
                dN = np.empty((8, 3))
                dN[:, 0] = _HEX_SIGNS[:, 0] * terms[:, 1] * terms[:, 2] / 8
                dN[:, 1] = _HEX_SIGNS[:, 1] * terms[:, 0] * terms[:, 2] / 8
                dN[:, 2] = _HEX_SIGNS[:, 2] * terms[:, 0] * terms[:, 1] / 8
                J = np.einsum("ia,eib->eab", dN, Xe)                    # J[a, b] = dx_b / dxi_a
                det = np.linalg.det(J)
                if np.any(det <= 0):
                    raise RuntimeError("fluid mesh: a hexahedron has a non-positive Jacobian")
                G = np.linalg.solve(J, np.broadcast_to(dN.T, (Xe.shape[0], 3, 8)))   # grad N (e, 3, 8)
                He += (wa * wb * wc * det)[:, None, None] * np.einsum("eai,eaj->eij", G, G)
    rows = np.repeat(hexes, 8, axis=1).ravel()
    cols = np.tile(hexes, (1, 8)).ravel()
    H = sp.csr_matrix((He.ravel(), (rows, cols)), shape=(nodes.shape[0],) * 2)
    return (0.5 * (H + H.T)).tocsr()


def _boundary_faces(nodes: np.ndarray, hexes: np.ndarray):
    """Boundary faces (global node quads, collapsed corners allowed), outward oriented."""
    faces = hexes[:, _HEX_FACES].reshape(-1, 4)
    owner = np.repeat(np.arange(hexes.shape[0]), 6)
    keys = [tuple(sorted(set(f))) for f in faces.tolist()]
    count: dict = {}
    for key in keys:
        count[key] = count.get(key, 0) + 1
    keep = np.array([len(k) >= 3 and count[k] == 1 for k in keys])
    faces, owner = faces[keep], owner[keep]
    # orientation: the area vector must point away from the owner element's centroid
    P = nodes[faces]
    area_vec = 0.5 * np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    out = P.mean(axis=1) - nodes[hexes[owner]].mean(axis=1)
    flip = np.einsum("ij,ij->i", area_vec, out) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces


def _face_quadrature(nodes: np.ndarray, faces: np.ndarray):
    """Per 2x2 Gauss point of each bilinear face: shape values (nf, 4), point (nf, 3), n dA (nf, 3)."""
    g, w = _gauss2()
    P = nodes[faces]                                   # (nf, 4, 3)
    for a, wa in zip(g, w):
        for b, wb in zip(g, w):
            N, dNa, dNb = bilinear_shapes(a, b)
            x = np.einsum("i,fik->fk", N, P)
            ta = np.einsum("i,fik->fk", dNa, P)
            tb = np.einsum("i,fik->fk", dNb, P)
            yield N, x, wa * wb * np.cross(ta, tb)


def rigid_columns(x: np.ndarray, about: np.ndarray) -> np.ndarray:
    """u (npts, 3, 6): motion of points x under unit translations 1-3 and rotations 4-6 about ``about``."""
    r = x - about
    u = np.zeros((x.shape[0], 3, 6))
    for j in range(3):
        u[:, j, j] = 1.0
        e = np.zeros(3)
        e[j] = 1.0
        u[:, :, 3 + j] = np.cross(e, r)
    return u


def rotation_gravity_stiffness(mass: float, g: float, s: Sequence[float]) -> np.ndarray:
    """6 x 6 Hessian of m g z_cg under a rigid motion (translation, rotation vector) about a point, the
    c.g. at s from it: 1/2 m g (e_z s' + s e_z') - m g s_z I on the rotations, zero elsewhere."""
    s = np.asarray(s, dtype=float)
    K = np.zeros((6, 6))
    K[3:, 3:] = 0.5 * mass * g * (np.outer(_E_Z, s) + np.outer(s, _E_Z)) - mass * g * s[2] * np.eye(3)
    return K


def _condensed_energy(H: sp.csr_matrix, Bw: np.ndarray, S: np.ndarray, m: int, surf_nodes: np.ndarray) -> np.ndarray:
    """F' H^+ F for compatible fluxes (1'F v = 0), F = [B_w  P_s S], by block elimination of the z levels
    from the bottom up.

    Nodes are level-major (m per level, the top level is the free surface), so H is block tridiagonal.
    Below the top only the nw wall columns B_w of F are nonzero (6 for a rigid tank, 6 per spanned node for
    a beam tank); on the top level F is [B_w  S]. F is never formed: it would hold n_nodes x (nw + m)
    numbers, nearly all zero (19 GB for a cylinder at mesh 40), where the elimination needs a level's at a
    time. One top node is grounded (phi = 0): H is singular (constant potential), and for compatible fluxes
    the constant does no work.
    """
    nn = H.shape[0]
    L = nn // m
    if L * m != nn or not np.array_equal(surf_nodes, np.arange((L - 1) * m, nn)):
        raise RuntimeError("fluid mesh: nodes are not level-major with the free surface on top")
    H = H.tocsr()
    sl = [slice(k * m, (k + 1) * m) for k in range(L)]
    nw = Bw.shape[1]
    nc = nw + m
    E = np.zeros((nc, nc))
    Sk = H[sl[0], sl[0]].toarray()
    Fw = Bw[sl[0]].copy()
    for k in range(L - 1):
        up = H[sl[k], sl[k + 1]].toarray()
        cf = cho_factor(Sk, lower=True, check_finite=False)
        Xk = cho_solve(cf, np.hstack([up, Fw]), check_finite=False)
        E[:nw, :nw] += Fw.T @ Xk[:, m:]
        Sk = H[sl[k + 1], sl[k + 1]].toarray() - up.T @ Xk[:, :m]
        Fw = Bw[sl[k + 1]] - up.T @ Xk[:, m:]
    Ft = np.hstack([Fw, S])
    keep = np.arange(1, m)                        # ground the first top node
    cf = cho_factor(Sk[np.ix_(keep, keep)], lower=True, check_finite=False)
    E += Ft[keep].T @ cho_solve(cf, Ft[keep], check_finite=False)
    return 0.5 * (E + E.T)
