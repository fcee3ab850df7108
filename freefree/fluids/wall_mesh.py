"""Coupling (3): the liquid of a tank whose wetted walls are the nodes of a structural mesh
(:func:`wall_mesh_liquid`): the wall's gravity potential, the flux of the interpolated wall motion and the
matching of the liquid's wall nodes to the structure's wet grids.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from ..quad import bilinear_shapes
from .elements import _boundary_faces, _face_quadrature, _integer, _point, rigid_columns, rotation_gravity_stiffness
from .liquid import (LiquidModel, _check_tank, _mesh_info, _potential_flow, _tank_mesh, _volume_constraint,
                     _w_rows_at)


def _wall_gravity_hessian(nodes: np.ndarray, faces: np.ndarray, z0: float) -> sp.csr_matrix:
    """Hessian of G(U) = int_walls ((z - z0)^2 / 2) n_z dA over the displaced bilinear wall faces, with
    respect to the nodal displacements U (3 per node, node-major), at U = 0.

    On a face x(xi) = sum_k N_k (P_k + U_k); with a = (z - z0)^2 / 2 and c = (x_xi x x_eta)_z (n_z dA per
    dxi deta) the integrand a c is a polynomial in U, and its exact Hessian is
    c0 d2a + a0 d2c + da dc' + dc da' with d2a[kz, lz] = N_k N_l, dc[kx] = N_k,xi y_eta - y_xi N_k,eta,
    dc[ky] = x_xi N_k,eta - N_k,xi x_eta, d2c[kx, ly] = N_k,xi N_l,eta - N_l,xi N_k,eta (3 x 3 Gauss: exact).
    By the divergence theorem rho g (G_walls + G_surface) = rho g int_Omega (z - z0) dV for the domain closed
    by the free surface: the Lagrangian of the liquid's gravity potential with the volume constraint."""
    nf = faces.shape[0]
    He = np.zeros((nf, 12, 12))
    ix = np.arange(4) * 3
    iy, iz = ix + 1, ix + 2
    for wq, N, Na, Nb, zeta, c0, da, dc in _wall_quadrature(nodes, faces, z0):
        d2a = np.zeros((12, 12))
        d2a[np.ix_(iz, iz)] = np.outer(N, N)
        d2c = np.zeros((12, 12))
        Bc = np.outer(Na, Nb) - np.outer(Nb, Na)
        d2c[np.ix_(ix, iy)] = Bc
        d2c[np.ix_(iy, ix)] = Bc.T
        He += wq * (c0[:, None, None] * d2a[None] + (0.5 * zeta ** 2)[:, None, None] * d2c[None]
                    + da[:, :, None] * dc[:, None, :] + dc[:, :, None] * da[:, None, :])
    dof = _face_dofs(faces)
    n = 3 * nodes.shape[0]
    H = sp.csr_matrix((He.ravel(), (np.repeat(dof, 12, axis=1).ravel(), np.tile(dof, (1, 12)).ravel())),
                      shape=(n, n))
    return (0.5 * (H + H.T)).tocsr()


def _face_dofs(faces: np.ndarray) -> np.ndarray:
    """(nf, 12): the translation DOF (3 per node, node-major) of each face's 4 nodes."""
    return (faces[:, :, None] * 3 + np.arange(3)[None, None, :]).reshape(faces.shape[0], 12)


def _wall_quadrature(nodes: np.ndarray, faces: np.ndarray, z0: float):
    """Per 3 x 3 Gauss point of the faces: weight, N, N_xi, N_eta, zeta = z - z0, c0 = (x_xi x x_eta)_z and
    the first derivatives da (nf, 12), dc (nf, 12) of a = zeta^2 / 2 and c w.r.t. the nodal displacements."""
    gq, wgt = np.polynomial.legendre.leggauss(3)
    P = nodes[faces]
    nf = faces.shape[0]
    ix = np.arange(4) * 3
    for a, wa in zip(gq, wgt):
        for b, wb in zip(gq, wgt):
            N, Na, Nb = bilinear_shapes(a, b)
            x = np.einsum("i,fik->fk", N, P)
            ta = np.einsum("i,fik->fk", Na, P)
            tb = np.einsum("i,fik->fk", Nb, P)
            zeta = x[:, 2] - z0
            c0 = ta[:, 0] * tb[:, 1] - ta[:, 1] * tb[:, 0]
            da = np.zeros((nf, 12))
            da[:, ix + 2] = zeta[:, None] * N[None, :]
            dc = np.zeros((nf, 12))
            dc[:, ix] = Na[None, :] * tb[:, 1:2] - ta[:, 1:2] * Nb[None, :]
            dc[:, ix + 1] = ta[:, 0:1] * Nb[None, :] - Na[None, :] * tb[:, 0:1]
            yield wa * wb, N, Na, Nb, zeta, c0, da, dc


def _wall_gravity_gradient(nodes: np.ndarray, faces: np.ndarray, z0: float) -> np.ndarray:
    """Gradient of G(U) (see :func:`_wall_gravity_hessian`) at U = 0: c0 da + a0 dc, 3 per node. rho g times
    it is minus the hydrostatic pressure load p = rho g (z0 - z) on the wall nodes (consistent)."""
    out = np.zeros(3 * nodes.shape[0])
    dof = _face_dofs(faces)
    for wq, _, _, _, zeta, c0, da, dc in _wall_quadrature(nodes, faces, z0):
        np.add.at(out, dof.ravel(), (wq * (c0[:, None] * da + (0.5 * zeta ** 2)[:, None] * dc)).ravel())
    return out


def _node_flux(nodes: np.ndarray, wall: np.ndarray, wall_node_col: np.ndarray, nw: int) -> np.ndarray:
    """B_w[i, 3 j + c] = int_wall N_i N_k n_c dA, k the liquid's wall nodes, j = wall_node_col[k] the wet
    structural grid at node k (the wall moves with the bilinear interpolation of the wet grids)."""
    Bw = np.zeros((nodes.shape[0], nw))
    for N, _, ndA in _face_quadrature(nodes, wall):
        for k in range(4):
            cols = 3 * wall_node_col[wall[:, k]]
            for c in range(3):
                vals = N[None, :] * (N[k] * ndA[:, c])[:, None]          # (nf, 4) rows i of the face
                np.add.at(Bw, (wall.ravel(), np.repeat(cols + c, 4)), vals.ravel())
    return Bw


@dataclass
class WallMeshLiquidModel(LiquidModel):
    """Liquid in a tank whose walls are a structural mesh (coupling (3)); matrices on [w (translations 1-3
    of each wet grid); f]. The wall moves with the bilinear interpolation of the wet grids' translations.

    The absolute K is the exact second-order gravity potential for that (linear) wall motion. A rigid
    rotation of the ERD frame moves a point by theta x (x0 - p0) + u + theta x u + 1/2 theta x (theta x d):
    its second-order parts, on which the hydrostatic wall load f = grad V works, are not in the absolute
    form, so :func:`merge` with ``erd_point`` adds them in ERD form: dK_rr = K_rot(c.g. - p0) - X'KX
    (:meth:`erd_stiffness_rr`: the exact alpha = -m g h) and dK_rm = (f_i x e_k) (:meth:`erd_coupling_rm`:
    the rigid rotation of a deformed tank). Then every rigid motion has zero residual and the uncontrolled
    system has exactly the two pendulum eigenvalues. (A structural model that carries K^g from the static
    hydrostatic pressure on its walls has these terms already: merge without ``erd_point``.)"""

    wet_grids: "np.ndarray | None" = None
    wet_xyz: "np.ndarray | None" = None
    wall_load: "np.ndarray | None" = None       # f = grad V on the w set (minus the hydrostatic nodal loads)

    @property
    def w_set(self) -> list[tuple[int, int]]:
        return [(int(gr), c) for gr in self.wet_grids for c in (1, 2, 3)]

    def erd_coupling_rm(self, components: Sequence[int] = (1, 2, 3, 4, 5, 6)) -> np.ndarray:
        """dK_rm (R x nw): the hydrostatic load's work on the second-order motion theta x u of a relative
        wall displacement u carried by a rigid rotation theta, sum_i f_i . (theta x u_i), i.e.
        dK_rm[theta_k, (i, c)] = (f_i x e_k)_c (zero on the translations)."""
        f = self.wall_load.reshape(-1, 3)
        out = np.zeros((len(components), f.shape[0] * 3))
        for r, c in enumerate(components):
            if int(c) >= 4:
                e = np.zeros(3)
                e[int(c) - 4] = 1.0
                out[r] = np.cross(f, e).ravel()
        return out

    def _w_positions(self) -> np.ndarray:
        return np.repeat(self.wet_xyz, 3, axis=0)

    def check_structure(self, dofs: DofTable) -> np.ndarray:
        return _w_rows_at(dofs, self.w_set, self.wet_grids, self.wet_xyz, "the wet grids of the tank's wall mesh",
                          "wet grid", "a wall node")

    def _rigid(self, about: np.ndarray) -> np.ndarray:
        X = np.zeros((3 * self.wet_grids.size + self.dofs.size, 6))
        X[:3 * self.wet_grids.size] = rigid_columns(self.wet_xyz, about).reshape(-1, 6)
        X[3 * self.wet_grids.size:] = rigid_columns(self.dofs.xyz, about)[:, 2, :]
        return X

    def erd_stiffness_rr(self, point: Sequence[float], components: Sequence[int] = (1, 2, 3, 4, 5, 6)):
        """dK_rr = K_rot(c.g. - p0) - X'KX (X: rigid-body vectors about p0 on [w; f]; X'KX does not depend
        on p0 since a rigid translation leaves the potential's Hessian unchanged)."""
        p0 = np.asarray(point, dtype=float)
        X = self._rigid(p0)
        d = rotation_gravity_stiffness(self.liquid_mass, self.g, self.cg - p0) - X.T @ self.stiffness @ X
        idx = [int(c) - 1 for c in components]
        return 0.5 * (d + d.T)[np.ix_(idx, idx)]

    def summary(self) -> dict:
        out = super().summary()
        out.update({"coupling": "wall mesh", "wet_grids": int(self.wet_grids.size),
                    "reference_point": self.grid_position.tolist()})
        out.pop("grid", None)
        return out


def _match_wet_grids(points: np.ndarray, wet_dofs: DofTable, who: str, tol: float) -> np.ndarray:
    """For each liquid wall node, the structural grid at its position (with translations 1-3)."""
    grids, first = np.unique(wet_dofs.grid, return_index=True)
    xyz = wet_dofs.xyz[first]
    scale = tol * max(1.0, float(np.max(np.abs(points))))
    keys = {tuple(np.round(p / scale).astype(np.int64)): int(gr) for p, gr in zip(xyz, grids)}
    out = np.empty(points.shape[0], dtype=np.int64)
    for k, p in enumerate(points):
        key = np.round(p / scale).astype(np.int64)
        hit = None
        for d in np.ndindex(3, 3, 3):                      # a point on a rounding boundary
            hit = keys.get(tuple(key + np.array(d) - 1))
            if hit is not None and np.max(np.abs(wet_dofs.grid_position(hit) - p)) <= scale:
                break
            hit = None
        if hit is None:
            raise InputError(f"{who}: the wet mesh does not close the liquid's volume: no structural grid at "
                             f"{np.round(p, 9).tolist()}, a node of the liquid's wall below the free surface (the "
                             "wall mesh needs grids at freefree.fluids.liquid_wall_points)")
        comps = set(wet_dofs.component[wet_dofs.grid == hit].tolist())
        if not {1, 2, 3} <= comps:
            raise InputError(f"{who}: wet grid {hit} has components {sorted(comps)}; a wall node needs its "
                             "translations 1, 2, 3")
        out[k] = hit
    return out


def _liquid_wall(shape: str, dims_f, h: float, n: int, rho: float, pos: np.ndarray):
    """The liquid mesh, its wall faces (every boundary face but the free surface) and wall nodes."""
    nodes, hexes, per_level, volume, m, cg, I_cg, _, _ = _tank_mesh(shape, dims_f, h, n, rho, pos)
    faces = _boundary_faces(nodes, hexes)
    top = np.all(np.abs(nodes[faces][:, :, 2] - (pos[2] + h)) <= 1e-9 * max(h, 1.0), axis=1)
    wall = faces[~top]
    return nodes, hexes, per_level, volume, m, cg, I_cg, wall, np.unique(wall)


def liquid_wall_points(shape: str, dims: Sequence[float], fill_height: float, n: int | None = None,
                       position: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The points (basic) where a wall mesh for :func:`wall_mesh_liquid` needs grids: the liquid mesh's wall
    nodes (bottom, and the sides up to the fill height with the contact line)."""
    dims_f, _, h, _, _, n = _check_tank("liquid_wall_points", shape, dims, fill_height, 1.0, 1.0, n)
    pos = _point("position", position, "liquid_wall_points")
    nodes, *_, wall_nodes = _liquid_wall(shape, dims_f, h, n, 1.0, pos)
    return nodes[wall_nodes]


def wall_mesh_liquid(dims: Sequence[float] = (1.0, 1.0, 1.0), fill_height: float = 0.5, rho: float = 1000.0,
                     g: float = 9.81, wet_dofs: DofTable | None = None, position: Sequence[float] = (0.0, 0.0, 0.0),
                     n: int | None = None, first_grid: int = 1001, tol: float = 1e-6, *,
                     shape: str = "box") -> WallMeshLiquidModel:
    """Liquid in a closed tank whose wetted walls are nodes of a structural mesh (coupling (3)).

    The tank (``shape`` "box": dims (a, b, height); "cylinder": (radius, height)) has its bottom centre at
    ``position``; the liquid mesh is that of :func:`rigid_tank_liquid` (``n`` across; box lines
    :func:`box_mesh_lines`). Every node of the liquid's wall (bottom and sides up to the fill height, the
    contact line included; :func:`liquid_wall_points`) must be a grid of ``wet_dofs`` (the structure's DOF
    table, translations 1-3) at the same position within ``tol`` (relative), else an InputError names the
    point: the wet mesh must close the liquid's volume.

    Matrices on [w (translations of the wet grids); f] with the volume constraint eliminated as for coupling
    (1): M = rho F' H^+ F with B_w from the interpolated wall motion, K_ww = rho g W' H_wall W
    (:func:`_wall_gravity_hessian`), K_ff = rho g S, K_fw = 0. For a rigid wall motion M and K reproduce the
    rigid tank's, except the second-order rotation term (see :class:`WallMeshLiquidModel`).
    """
    who = "wall_mesh_liquid"
    dims_f, height, h, rho, g, n = _check_tank(who, shape, dims, fill_height, rho, g, n)
    if not isinstance(wet_dofs, DofTable):
        raise InputError(f"{who}: wet_dofs (the DOF table of the tank's wall mesh) is required")
    pos = _point("position", position, who)
    first_grid = _integer("first_grid", first_grid, 0, who)
    nodes, hexes, per_level, volume, m, cg, I_cg, wall, wall_nodes = _liquid_wall(shape, dims_f, h, n, rho, pos)
    z_top = pos[2] + h
    wet = _match_wet_grids(nodes[wall_nodes], wet_dofs, who, tol)
    wet_grids, col_of = np.unique(wet, return_inverse=True)
    node_col = np.full(nodes.shape[0], -1)
    node_col[wall_nodes] = col_of
    nw = 3 * wet_grids.size
    M_full, Bw, S, areas, surf_nodes = _potential_flow(
        nodes, hexes, per_level, z_top, h, rho, None, nw, flux=lambda nd, wl: _node_flux(nd, wl, node_col, nw))
    ns = surf_nodes.size
    sxyz = nodes[surf_nodes]
    Wsel = sp.csr_matrix((np.ones(3 * wall_nodes.size),
                          (np.repeat(3 * wall_nodes, 3) + np.tile(np.arange(3), wall_nodes.size),
                           np.repeat(3 * col_of, 3) + np.tile(np.arange(3), wall_nodes.size))),
                         shape=(3 * nodes.shape[0], nw))
    K_full = np.zeros((nw + ns, nw + ns))
    K_full[:nw, :nw] = rho * g * (Wsel.T @ (_wall_gravity_hessian(nodes, wall, z_top) @ Wsel)).toarray()
    wall_load = rho * g * (Wsel.T @ _wall_gravity_gradient(nodes, wall, z_top))
    K_full[nw:, nw:] = rho * g * S
    M, K, ind, dep, dep_row = _volume_constraint(M_full, K_full, Bw.sum(axis=0), areas, sxyz, pos, h, nw)
    sgrids = first_grid + np.arange(ns)
    clash = set(sgrids.tolist()) & set(wet_dofs.grid.tolist())
    if clash:
        raise InputError(f"{who}: the surface grids {first_grid}..{first_grid + ns - 1} include structural grid "
                         f"{min(clash)}; choose first_grid above the structural grids")
    dofs = DofTable(sgrids[ind], np.full(ind.size, 3), sxyz[ind])
    wet_xyz = np.array([wet_dofs.grid_position(int(gr)) for gr in wet_grids])
    return WallMeshLiquidModel(shape, tuple(dims_f), h, rho, g, pos, int(wet_grids[0]), pos.copy(), dofs, M, K, m,
                               volume, cg, I_cg, sgrids, sxyz, areas, int(sgrids[dep]), dep_row,
                               _mesh_info(nodes, hexes, ns, n), wet_grids=wet_grids, wet_xyz=wet_xyz,
                               wall_load=np.asarray(wall_load).ravel())
