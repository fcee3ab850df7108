"""The section motion of a beam (:class:`BeamSpan`), the gravity stiffness of the liquid its sections carry
(:func:`section_gravity_stiffness`), :class:`BeamLiquidModel` and :func:`beam_tank_liquid`.

Coupling (2): a tank riding on the cross-sections of a beam along z (:func:`beam_tank_liquid`)
---------------------------------------------------------------------------------------------
The w set is the 6 DOF of the beam nodes whose elements the liquid overlaps. Each horizontal section moves
rigidly with the beam (:class:`BeamSpan`: Hermite lateral translation with rotations theta_y = u_x',
theta_x = -u_y', linear axial translation and torsion, as in beam3d's elements), so the wall motion of a
point r off the axis at height z is u = a(z) + theta(z) x r. The same potential-flow discretisation gives
M = rho F' H^+ F with B_w on the nw = 6 x nodes beam columns, and the volume constraint is eliminated
exactly as for the rigid tank in :mod:`freefree.fluids.liquid` (c_w = 1' B_w: only the bottom flux is
nonzero, lateral sections translate and twist without changing the enclosed area).

Gravity: the rest liquid carried along by the sections, phi(x0) = x0 + a(z) + (R(theta(z)) - I) r, is not
volume preserving when the beam bends or stretches, so the layer between its top and the actual surface
has volume -dV_phi exactly and

    V = rho g int_{phi(Omega0)} (z - z0) dV + 1/2 rho g int_S (eta^2 - zeta^2) dA + const,

(z0 the rest surface height: the first term is minus the work of the hydrostatic pressure on the wall
motion, including its second-order volume change). K_ww = K_phi - rho g U' S U, K_ff = rho g S, K_fw = 0;
K_phi is :func:`section_gravity_stiffness`. For a rigid beam motion K_phi = K_rot(c.g. - p_b), p_b the
axis point at the tank bottom, and M, K on [rigid beam motion; f] are exactly those of the rigid tank on a
grid at p_b; :func:`merge` adds K_rot(c.g. - p0) - K_rot(c.g. - p_b) for an ERD point p0 (as for coupling
(1)), which gives alpha = -m g h about p0 for a beam without prestress. With a dead-load K^g of the beam
carrying the liquid's weight from the tank bottom down, that correction is already in K^g: call merge
without ``erd_point`` then (else the lever arm p0..p_b is counted twice).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..dofsets import DofTable
from ..errors import InputError
from .elements import _integer, _point, rigid_columns
from .liquid import (LiquidModel, _check_tank, _mesh_info, _potential_flow, _tank_mesh, _volume_constraint,
                     _w_rows_at)


class BeamSpan:
    """Section motion of a straight beam along z over consecutive beam nodes (the tank's span).

    Euler-Bernoulli kinematics consistent with :mod:`freefree.builders.beam3d`: in each element (nodes 1, 2
    at z1, z2, L = z2 - z1, xi = (z - z1) / L) the lateral translations are the cubic Hermite interpolation
    of the nodal translations and slopes, du_x/dz = theta_y and du_y/dz = -theta_x,

        H = [1 - 3 xi^2 + 2 xi^3,  L (xi - 2 xi^2 + xi^3),  3 xi^2 - 2 xi^3,  L (xi^3 - xi^2)],

    the section rotations about x, y are the slopes of that interpolation (theta_y = u_x', theta_x = -u_y'),
    axial translation and torsion are linear. A section (horizontal plane at height z) moves rigidly:
    a point at r = (x - x_axis, y - y_axis, 0) from the axis moves by u = a(z) + theta(z) x r.
    The w set is the 6 DOF of the span's nodes, node by node, components 1..6.
    """

    def __init__(self, grids: np.ndarray, xyz: np.ndarray):
        self.grids = np.asarray(grids, dtype=np.int64)
        self.xyz = np.asarray(xyz, dtype=float)
        self.z = self.xyz[:, 2]
        self.axis_xy = self.xyz[0, :2].copy()
        self.nw = 6 * self.grids.size

    @property
    def w_set(self) -> list[tuple[int, int]]:
        return [(int(gr), c) for gr in self.grids for c in range(1, 7)]

    def rows(self, z):
        """q, dq (npts, 6, nw): a_x, a_y, a_z, theta_x, theta_y, theta_z at heights z and their d/dz."""
        z = np.atleast_1d(np.asarray(z, dtype=float))
        zs = self.z
        lo, hi = np.minimum(zs[:-1], zs[1:]), np.maximum(zs[:-1], zs[1:])
        q = np.zeros((z.size, 6, self.nw))
        dq = np.zeros_like(q)
        tol = 1e-9 * max(1.0, float(np.max(np.abs(zs))))
        for i, zi in enumerate(z):
            inside = np.flatnonzero((zi >= lo - tol) & (zi <= hi + tol))
            if not inside.size:
                raise RuntimeError(f"BeamSpan: height {zi} is outside the span")
            e = int(inside[0])
            L = zs[e + 1] - zs[e]
            x = (zi - zs[e]) / L
            H = np.array([1 - 3 * x * x + 2 * x ** 3, L * (x - 2 * x * x + x ** 3), 3 * x * x - 2 * x ** 3,
                          L * (x ** 3 - x * x)])
            dH = np.array([(6 * x * x - 6 * x) / L, 1 - 4 * x + 3 * x * x, (6 * x - 6 * x * x) / L,
                           3 * x * x - 2 * x])
            d2H = np.array([(12 * x - 6) / L ** 2, (6 * x - 4) / L, (6 - 12 * x) / L ** 2, (6 * x - 2) / L])
            lin, dlin = np.array([1 - x, x]), np.array([-1.0, 1.0]) / L
            c1, c2 = 6 * e, 6 * e + 6
            ux, uy, uz, tx, ty, tz = (np.array([c1 + k, c2 + k]) for k in range(6))
            xz_cols = np.array([ux[0], ty[0], ux[1], ty[1]])        # plane x-z: (u_x, theta_y = u_x')
            yz_cols = np.array([uy[0], tx[0], uy[1], tx[1]])        # plane y-z: (u_y, -theta_x = u_y')
            sgn = np.array([1.0, -1.0, 1.0, -1.0])
            q[i, 0, xz_cols] = H
            q[i, 1, yz_cols] = sgn * H
            q[i, 2, uz] = lin
            q[i, 3, yz_cols] = -sgn * dH
            q[i, 4, xz_cols] = dH
            q[i, 5, tz] = lin
            dq[i, 0, xz_cols] = dH
            dq[i, 1, yz_cols] = sgn * dH
            dq[i, 2, uz] = dlin
            dq[i, 3, yz_cols] = -sgn * d2H
            dq[i, 4, xz_cols] = d2H
            dq[i, 5, tz] = dlin
        return q, dq

    def motion(self, x: np.ndarray) -> np.ndarray:
        """u (npts, 3, nw): motion of points x (moving with their sections) for each unit w DOF."""
        x = np.asarray(x, dtype=float)
        q, _ = self.rows(x[:, 2])
        rx = (x[:, 0] - self.axis_xy[0])[:, None]
        ry = (x[:, 1] - self.axis_xy[1])[:, None]
        u = np.empty((x.shape[0], 3, self.nw))
        u[:, 0] = q[:, 0] - q[:, 5] * ry
        u[:, 1] = q[:, 1] + q[:, 5] * rx
        u[:, 2] = q[:, 2] + q[:, 3] * ry - q[:, 4] * rx
        return u

    def breakpoints(self, z_from: float, z_to: float) -> np.ndarray:
        inner = self.z[(self.z > z_from) & (self.z < z_to)]
        return np.unique(np.concatenate([[z_from, z_to], inner]))


def _sym(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.outer(a, b) + np.outer(b, a)


def section_gravity_stiffness(span: BeamSpan, z_bottom: float, z_surface: float, area: float,
                              first_moment: Sequence[float], second_moment: np.ndarray, rho: float,
                              g: float, n_gauss: int = 5) -> np.ndarray:
    """K_phi (nw x nw): Hessian of V_phi = rho g int_{phi(Omega0)} (z - z0) dV, the gravity potential of the
    rest liquid carried along by the beam sections, measured from the rest surface height z0.

    The rest liquid (prismatic, section area A, first moment A e and second moments J_ij = int r_i r_j dA
    of the section about the beam axis) is mapped section by section, phi(x0) = x0 + a(z) + (R(theta(z)) - I) r
    with r the horizontal offset from the axis. To second order, with u1 = a + theta x r,
    u2 = 1/2 theta x (theta x r), the integrand (phi_z - z0) det(grad phi) is

        (z - z0) J2 + u1_z div u1 + u2_z,   div u1 = a_z' + theta_x' r_y - theta_y' r_x,
        J2 = 1/2 (theta_x^2 + theta_y^2) + 1/2 theta_z (theta_h' . r) - 1/2 theta_z' (theta_h . r),
        u1_z = a_z + theta_x r_y - theta_y r_x,   u2_z = 1/2 theta_z (theta_h . r),

    (Euler-Bernoulli: a_x' = theta_y, a_y' = -theta_x), integrated over each section in closed form and
    along z by Gauss quadrature between the beam nodes (exact: polynomial in each element).
    For a rigid beam motion (theta' = 0, a_z' = 0) this is K_rot(c.g. - p_b), p_b the axis point at the tank
    bottom: alpha = -m g (z_cg - z_bottom) on theta_x and theta_y, m g e / 2 on (theta_h, theta_z).
    """
    e = np.asarray(first_moment, dtype=float) / area         # centroid offset from the beam axis
    Ae = area * e
    J = np.asarray(second_moment, dtype=float)
    Jxx, Jyy, Jxy = J[0, 0], J[1, 1], J[0, 1]
    gx, gw = np.polynomial.legendre.leggauss(n_gauss)
    K = np.zeros((span.nw, span.nw))
    bp = span.breakpoints(z_bottom, z_surface)
    for z1, z2 in zip(bp[:-1], bp[1:]):
        zq = 0.5 * (z1 + z2) + 0.5 * (z2 - z1) * gx
        wq = 0.5 * (z2 - z1) * gw
        q, dq = span.rows(zq)
        for k in range(zq.size):
            # a point's rows are nonzero on its element's two nodes only: the Hessian is built on those
            # columns (12), not on the whole w set, which made K_phi cost (6 S)^2 per point for S beam nodes
            cols = np.flatnonzero(np.any(q[k] != 0, axis=0) | np.any(dq[k] != 0, axis=0))
            ax, ay, az, tx, ty, tz = q[k][:, cols]
            _, _, daz, dtx, dty, dtz = dq[k][:, cols]
            s = zq[k] - z_surface
            th_r = tx * Ae[0] + ty * Ae[1]                     # int (theta_h . r) dA, a row
            dth_r = dtx * Ae[0] + dty * Ae[1]
            Hk = s * (area * (np.outer(tx, tx) + np.outer(ty, ty)) + 0.5 * _sym(tz, dth_r) - 0.5 * _sym(dtz, th_r))
            Hk += area * _sym(daz, az) + _sym(daz, tx * Ae[1] - ty * Ae[0]) + _sym(az, dtx * Ae[1] - dty * Ae[0])
            Hk += Jyy * _sym(dtx, tx) - Jxy * (_sym(dtx, ty) + _sym(dty, tx)) + Jxx * _sym(dty, ty)
            Hk += 0.5 * _sym(tz, th_r)
            K[np.ix_(cols, cols)] += wq[k] * Hk
    K = rho * g * K
    return 0.5 * (K + K.T)


@dataclass
class BeamLiquidModel(LiquidModel):
    """Liquid in a tank riding on the cross-sections of a beam along z (coupling (2)); matrices on
    [w (6 DOF of each spanned beam node, node by node); f].

    ``grid`` is the lowest spanned node, ``grid_position`` the reference point p_b (the beam axis at the
    tank bottom) about which the delivered absolute K gives X'KX = K_rot(c.g. - p_b); :meth:`erd_stiffness_rr`
    and :func:`merge` add K_rot(c.g. - p0) - K_rot(c.g. - p_b) for an ERD point p0, as for a rigid tank on a
    grid at p_b. ``wall_gravity_stiffness`` is K_phi on the w set (see :func:`section_gravity_stiffness`).
    """

    span: "BeamSpan | None" = None
    z_bottom: float = 0.0
    wall_gravity_stiffness: "np.ndarray | None" = None

    @property
    def w_set(self) -> list[tuple[int, int]]:
        return self.span.w_set

    def _w_positions(self) -> np.ndarray:
        return np.repeat(self.span.xyz, 6, axis=0)

    def check_structure(self, dofs: DofTable) -> np.ndarray:
        return _w_rows_at(dofs, self.w_set, self.span.grids, self.span.xyz, "the beam nodes the tank rides on",
                          "beam grid", "the beam node")

    def _rigid(self, about: np.ndarray) -> np.ndarray:
        """Rigid-body vectors (nw + F) x 6 about ``about`` on [w; f]."""
        from ..erd import rigid_body_vectors
        nw = self.span.nw
        X = np.zeros((nw + self.dofs.size, 6))
        w = DofTable(np.repeat(self.span.grids, 6), np.tile(np.arange(1, 7), self.span.grids.size),
                     np.repeat(self.span.xyz, 6, axis=0))
        X[:nw] = rigid_body_vectors(w, about).toarray()
        X[nw:] = rigid_columns(self.dofs.xyz, about)[:, 2, :]
        return X

    def summary(self) -> dict:
        out = super().summary()
        out.update({"coupling": "beam sections", "beam_grids": self.span.grids.tolist(),
                    "z_bottom": self.z_bottom, "reference_point": self.grid_position.tolist()})
        out.pop("grid", None)
        return out


def _beam_chain(beam_dofs) -> tuple[np.ndarray, np.ndarray]:
    """Beam nodes (grids with all 6 components) in DOF-table order: consecutive ones form the elements."""
    dofs = beam_dofs.dofs if hasattr(beam_dofs, "dofs") and not isinstance(beam_dofs, DofTable) else beam_dofs
    if not isinstance(dofs, DofTable):
        raise InputError("beam_tank_liquid: beam_dofs must be the beam's DofTable (or a model with .dofs)")
    _, first = np.unique(dofs.grid, return_index=True)
    grids = dofs.grid[np.sort(first)]
    xyz = np.array([dofs.grid_position(int(gr)) for gr in grids])
    for gr in grids:
        comps = set(dofs.component[dofs.grid == gr].tolist())
        if not {1, 2, 3, 4, 5, 6} <= comps:
            raise InputError(f"beam_tank_liquid: beam grid {int(gr)} does not have all 6 components "
                             f"(has {sorted(comps)}); beam_dofs must be a beam's DOF table")
    if grids.size < 2:
        raise InputError("beam_tank_liquid: beam_dofs must hold at least two beam nodes")
    return grids, xyz


def beam_tank_liquid(shape: str = "cylinder", dims: Sequence[float] = (1.0, 1.0), fill_height: float = 0.5,
                     rho: float = 1000.0, g: float = 9.81, beam_dofs=None, z_bottom: float = 0.0,
                     axis_xy: Sequence[float] | None = None, n: int | None = None,
                     first_grid: int = 1001) -> BeamLiquidModel:
    """Liquid in a closed tank whose wall moves with the cross-sections of a beam along z (coupling (2)).

    The tank (shape and dims as in :func:`rigid_tank_liquid`) has its flat bottom at height ``z_bottom`` and
    its vertical axis at ``axis_xy`` (default: the beam axis; an offset is allowed, the sections move
    rigidly). The beam is given by its DOF table ``beam_dofs`` (e.g. ``beam3d(...).dofs``); consecutive beam
    nodes in table order are the elements (beam3d's polyline). The elements that the liquid (z_bottom to
    z_bottom + fill_height) overlaps must be straight along z; their nodes' 6 DOF are the w set. Wall motion
    at height z: :class:`BeamSpan` (Hermite lateral, linear axial/torsion, sections rigid).

    Matrices (absolute, on [w; f], volume constraint eliminated exactly as for the rigid tank):

        M = rho F' H^+ F with B_w[:, j] = int_wall N (u_j . n) dA, u_j the section motion of beam DOF j;
        K_ww = K_phi - rho g U' S U,  K_ff = rho g S,  K_fw = 0,  U = u_z of each w column at the surface;

    K_phi from :func:`section_gravity_stiffness`. Under a rigid beam motion the wall motion is the rigid one,
    so M and K on [rigid beam motion; f] equal :func:`rigid_tank_liquid` on a grid at p_b (the axis at the
    bottom) exactly. The liquid's weight is assumed to enter the beam at the tank bottom (z_bottom): a dead
    load prestress of the beam (K^g) should carry it from there down; the liquid's own K_phi holds the rest
    of its pendulum effect (-m g (z_cg - z_bottom) for a rigid rotation).
    """
    who = "beam_tank_liquid"
    dims_f, height, h, rho, g, n = _check_tank(who, shape, dims, fill_height, rho, g, n)
    if beam_dofs is None:
        raise InputError(f"{who}: beam_dofs (the DOF table of the beam the tank rides on) is required")
    try:
        zb = float(z_bottom)
    except (TypeError, ValueError):
        zb = float("nan")
    if not np.isfinite(zb):
        raise InputError(f"{who}: z_bottom must be a finite number, got {z_bottom!r}")
    first_grid = _integer("first_grid", first_grid, 0, who)
    grids, xyz = _beam_chain(beam_dofs)
    z0 = zb + h
    zt = zb + height
    lo = np.minimum(xyz[:-1, 2], xyz[1:, 2])
    hi = np.maximum(xyz[:-1, 2], xyz[1:, 2])
    scale = 1e-9 * max(1.0, float(np.max(np.abs(xyz))))
    desc = f"beam grids {int(grids[0])}..{int(grids[-1])}, z from {float(xyz[:, 2].min())} to " \
           f"{float(xyz[:, 2].max())}"
    if not np.any((hi > zb + scale) & (lo < zt - scale)):
        raise InputError(f"{who}: the tank (z from {zb} to {zt}) does not overlap the beam it rides on ({desc})")
    els = np.flatnonzero((hi > zb + scale) & (lo < z0 - scale))
    if not els.size or np.any(np.diff(els) != 1) or lo[els].min() > zb + scale or hi[els].max() < z0 - scale:
        raise InputError(f"{who}: the liquid (z from {zb} to {z0}) is not covered by consecutive elements of "
                         f"the beam it rides on ({desc}); the tank must lie along the beam")
    nodes_idx = np.arange(els[0], els[-1] + 2)
    sx = xyz[nodes_idx]
    if np.max(np.abs(sx[:, :2] - sx[0, :2])) > 1e-9 * max(1.0, float(np.max(np.abs(sx)))) or \
            np.any(np.diff(sx[:, 2]) * np.sign(sx[-1, 2] - sx[0, 2]) <= 0):
        raise InputError(f"{who}: the beam is not straight along z where the tank rides on it (grids "
                         f"{int(grids[nodes_idx[0]])}..{int(grids[nodes_idx[-1]])}); coupling (2) needs a "
                         "beam along the launcher axis z")
    span = BeamSpan(grids[nodes_idx], sx)
    axis = span.axis_xy.copy() if axis_xy is None else _point("axis_xy", axis_xy, who, size=2)
    pos = np.array([axis[0], axis[1], zb])
    p_b = np.array([span.axis_xy[0], span.axis_xy[1], zb])
    nw = span.nw

    nodes, hexes, per_level, volume, m, cg, I_cg, area, sec = _tank_mesh(shape, dims_f, h, n, rho, pos)
    M_full, Bw, S, areas, surf_nodes = _potential_flow(nodes, hexes, per_level, z0, h, rho, span.motion, nw)
    ns = surf_nodes.size
    sxyz = nodes[surf_nodes]

    e = axis - span.axis_xy
    J = sec + area * np.outer(e, e)                           # second moments about the beam axis
    K_phi = section_gravity_stiffness(span, zb, z0, area, area * e, J, rho, g)
    U = span.motion(sxyz)[:, 2, :]
    K_full = np.zeros((nw + ns, nw + ns))
    K_full[:nw, :nw] = K_phi - rho * g * (U.T @ S @ U)
    K_full[nw:, nw:] = rho * g * S
    M, K, ind, dep, dep_row = _volume_constraint(M_full, K_full, Bw.sum(axis=0), areas, sxyz, pos, h, nw)

    sgrids = first_grid + np.arange(ns)
    clash = set(sgrids.tolist()) & set(grids.tolist())
    if clash:
        raise InputError(f"{who}: the surface grids {first_grid}..{first_grid + ns - 1} include beam grid "
                         f"{min(clash)}; choose first_grid above the structural grids")
    dofs = DofTable(sgrids[ind], np.full(ind.size, 3), sxyz[ind])
    return BeamLiquidModel(shape, tuple(dims_f), h, rho, g, pos, int(span.grids[np.argmin(span.z)]), p_b, dofs,
                           M, K, m, volume, cg, I_cg, sgrids, sxyz, areas, int(sgrids[dep]), dep_row,
                           _mesh_info(nodes, hexes, ns, n), span=span, z_bottom=zb,
                           wall_gravity_stiffness=K_phi)
