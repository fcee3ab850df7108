"""The liquid model and coupling (1): the liquid of a rigid tank riding on one structural grid
(:func:`rigid_tank_liquid`), and the potential-flow steps that couplings (2) and (3) share (tank
checks and mesh, wall flux, condensed mass, exact volume constraint).

Unknowns
--------
- w: the 6 DOF (translations 1-3, rotations 4-6) of the structural grid the rigid tank rides on
  (coupling (1));
- f: the absolute vertical displacements eta_i of free-surface points (new grids, component 3).

Kinetic energy (mass matrix, ABSOLUTE coordinates)
--------------------------------------------------
Incompressible inviscid potential flow, v = grad phi, Laplace in the liquid. The normal velocity on the
wetted walls is that of the rigid tank motion u(x) = t + theta x (x - x_G) (x_G the grid), on the free
surface it is d eta / dt. Trilinear finite elements for phi (hexahedra; the cylinder uses a polar mesh whose
axis elements are collapsed hexahedra, i.e. prisms) give

    H phi = F v,   H = int grad N grad N' dV,   F = [B_w  P_s S],
    B_w[:, j] = int_wall N (u_j . n) dA,   S = int_surface N N' dA   (consistent surface matrix),

and the interior potentials are condensed out: T = 1/2 rho v' F' H^+ F v, i.e. M = rho F' H^+ F (one
potential node grounded; exact for compatible v, since a constant potential does no work then).

Volume conservation is exact: div u = 0 for a rigid motion, so the flux balance 1'F v = 0 reads
int_S (eta - u_z) dA = 0, i.e. sum_i A_i eta_i + c_w' w = 0 with A_i = int N_i dA and c_w = 1' B_w.
It is eliminated like a multipoint constraint: one surface point (the one nearest the tank axis, the
*dependent* point) is

    eta_d = -(c_w' w + sum_{i != d} A_i eta_i) / A_d

so the liquid's DOF table has the other surface grids only; :meth:`LiquidModel.surface_displacements`
recovers all of them. The recovery is exact for rigid motions (eta_i = u_z(x_i) for all i).

Potential energy (stiffness)
----------------------------
Exact gravity potential V = rho g int z dV of the liquid after a rigid tank motion (rotation vector theta,
R = exp[theta x], about the grid x_G, translation t) with a free surface z = z0 + eta(x, y). Split the liquid
into the rigidly moved rest liquid plus the layer between the moved rest surface (height z0 + zeta(x, y),
zeta = u_z to first order) and the actual surface. The layer's volume is zero (incompressible), so its z0
term vanishes exactly, and to second order

    V = m g z_cg(t, theta) + 1/2 rho g int_S (eta^2 - zeta^2) dA,
    z_cg = z_cg0 + t_z + e_z.(theta x d) + 1/2 e_z.(theta x (theta x d)),   d = c.g. - x_G.

Hessian (absolute form on [w; f], before the constraint is eliminated):

    K_ff = rho g S                                                 (free-surface stiffness)
    K_ww = K_rot(d) - rho g U' S U,   U = [u_z of each w column at the surface points]
    K_rot(s) = 1/2 m g (e_z s' + s e_z') - m g s_z I   (on the rotations; 0 on translations)
    K_fw = 0

so the gravity coupling between the free surface and the rotations is zero in absolute coordinates;
through the eliminated point it appears in the reduced matrices (eta_d depends on w).
Under a rigid motion (eta = u_z) the layer term cancels exactly (same S on both terms), so the residual
moments are X'KX = K_rot(c.g. - x_G): with the c.g. a height h above the grid, alpha = -m g h on
theta_x and theta_y, alpha_xy = 0 for gravity along z, and (theta_x, theta_z) = m g d_x / 2,
(theta_y, theta_z) = m g d_y / 2 when the c.g. is off the grid's vertical.

ERD point elsewhere (ERD form)
------------------------------
Linear rigid vectors X_nr (docs/method.md 3) cannot make X'KX depend on where the rotation axis is (X about
another point is X A, a congruence): the exact potential under a finite rotation about the ERD point p0
is K_rot(c.g. - p0), not K_rot(c.g. - x_G). So when p0 != x_G the difference

    dK_rr = K_rot(c.g. - p0) - K_rot(c.g. - x_G)    (R x R, rotation block only)

is delivered as an (R+N)-square ERD-form stiffness (only its rr block nonzero), see :func:`merge`. Then
alpha = -m g h with h the c.g. height above the ERD point, and moving the ERD point by dh changes alpha by
-m g dh. Control replaces K_rr anyway, so the controlled results do not depend on p0 (nor on dK_rr).

Mass properties: the rigid-body mass matrix X'MX of this potential flow has the liquid's mass rho V and
c.g. exactly; its rotational inertia is the *potential-flow* (Zhukovsky) inertia of the liquid in the
tank closed by the surface (smaller than the frozen liquid's: e.g. zero about the axis of a circular
cylinder, rho L (I_p - J_t) for a prism, J_t the Saint-Venant torsion constant of its section).
:class:`LiquidModel` reports both: ``rigid_inertia_cg`` (liquid moving as a solid) and the potential one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from ..dofsets import DofTable
from ..errors import InputError
from ..factor import check_memory
from ..formats.limits import default_max_matrix_bytes
from .elements import (Z_GROWTH, Z_MAX_FACTOR, _boundary_faces, _box_mesh, _condensed_energy, _cylinder_mesh,
                       _face_quadrature, _integer, _laplacian, _point, _positive, rigid_columns,
                       rotation_gravity_stiffness)


@dataclass
class LiquidModel:
    """Liquid of a rigid tank riding on structural grid ``grid``; matrices on [w (6 DOF of the grid); f].

    ``mass``/``stiffness`` are ABSOLUTE-coordinate matrices ((6 + F) square, rows ordered as
    ``wf_dofs``: the grid's components 1..6, then the surface grids of ``dofs``). They are exact for an
    ERD point at the grid; for another ERD point :meth:`erd_stiffness_rr` gives the ERD-form correction
    of K_rr (:func:`merge` packs it into an (R+N)-square matrix).
    """

    shape: str
    dims: tuple
    fill_height: float
    rho: float
    g: float
    position: np.ndarray              # bottom centre of the tank
    grid: int
    grid_position: np.ndarray
    dofs: DofTable                    # surface grids (component 3), the f-set
    mass: np.ndarray
    stiffness: np.ndarray
    liquid_mass: float
    volume: float
    cg: np.ndarray                    # absolute
    rigid_inertia_cg: np.ndarray      # the liquid moving as a solid, about its c.g.
    surface_grids: np.ndarray         # all surface grids, dependent one included
    surface_xyz: np.ndarray
    surface_areas: np.ndarray         # A_i = int N_i dA
    dependent_grid: int
    dependent_row: np.ndarray         # eta_d = dependent_row @ [w; f]
    mesh: dict = field(default_factory=dict)

    @property
    def w_set(self) -> list[tuple[int, int]]:
        return [(self.grid, c) for c in range(1, 7)]

    @property
    def f_set(self) -> list[tuple[int, int]]:
        return [(int(gr), 3) for gr in self.dofs.grid]

    @property
    def wf_dofs(self) -> list[tuple[int, int]]:
        return self.w_set + self.f_set

    @property
    def surface_area(self) -> float:
        return float(self.surface_areas.sum())

    def potential_inertia(self, about: Sequence[float] | None = None) -> np.ndarray:
        """3 x 3 rotational inertia of the potential flow (tank closed by the surface) about a point."""
        about = self.grid_position if about is None else np.asarray(about, float)
        X = self._rigid(about)
        return (X.T @ self.mass @ X)[3:, 3:]

    def _rigid(self, about: np.ndarray) -> np.ndarray:
        """Rigid-body vectors (6 + F) x 6 about ``about`` on [w; f]."""
        X = np.zeros((6 + self.dofs.size, 6))
        X[:6] = np.eye(6)
        r = self.grid_position - about
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            X[:3, 3 + k] = np.cross(e, r)
        X[6:] = rigid_columns(self.dofs.xyz, about)[:, 2, :]
        return X

    def erd_stiffness_rr(self, point: Sequence[float], components: Sequence[int] = (1, 2, 3, 4, 5, 6)):
        """dK_rr = K_rot(c.g. - p0) - K_rot(c.g. - x_G) on the ERD components (ERD-form correction)."""
        p0 = np.asarray(point, dtype=float)
        d = rotation_gravity_stiffness(self.liquid_mass, self.g, self.cg - p0) - \
            rotation_gravity_stiffness(self.liquid_mass, self.g, self.cg - self.grid_position)
        idx = [int(c) - 1 for c in components]
        return d[np.ix_(idx, idx)]

    def surface_displacements(self, x_wf: np.ndarray) -> np.ndarray:
        """eta at all surface grids (``surface_grids`` order) from values on [w; f] (vector or columns)."""
        x_wf = np.asarray(x_wf)
        F, nw = self.dofs.size, len(self.w_set)
        out = np.zeros((self.surface_grids.size,) + x_wf.shape[1:], dtype=x_wf.dtype)
        ind = np.flatnonzero(self.surface_grids != self.dependent_grid)
        out[ind] = x_wf[nw:nw + F]
        out[self.surface_grids == self.dependent_grid] = self.dependent_row @ x_wf
        return out

    def _w_positions(self) -> np.ndarray:
        return np.tile(self.grid_position, (6, 1))

    def wf_table(self) -> DofTable:
        """The DOF table of the matrices' rows [w; f] (w at its structural grid positions, f at the surface
        grids), so the liquid can be assembled with the structure as a substructure at the w grids."""
        w = np.asarray(self.w_set, dtype=int)
        return DofTable(np.concatenate([w[:, 0], self.dofs.grid]), np.concatenate([w[:, 1], self.dofs.component]),
                        np.vstack([self._w_positions(), self.dofs.xyz]))

    def sloshing_frequencies_hz(self, n: int = 6) -> np.ndarray:
        """The lowest sloshing frequencies with the tank held fixed (w = 0): K_ff eta = omega^2 M_ff eta."""
        from scipy.linalg import eigh
        nw = len(self.w_set)
        lam = eigh(self.stiffness[nw:, nw:], self.mass[nw:, nw:], eigvals_only=True)
        return np.sqrt(np.maximum(lam[:n], 0.0)) / (2 * np.pi)

    def check_structure(self, dofs: DofTable) -> np.ndarray:
        """Rows of the w set in a structural DOF table, which must hold the grid(s) where the liquid was
        built (:func:`merge`)."""
        w_rows = dofs.indices(self.w_set, what=f"merge: the grid {self.grid} of the liquid")
        p = dofs.grid_position(self.grid)
        if np.max(np.abs(p - self.grid_position)) > 1e-9 * (1 + np.max(np.abs(p))):
            raise InputError(f"merge: grid {self.grid} is at {p.tolist()} but the liquid was built for a grid at "
                             f"{self.grid_position.tolist()}")
        return w_rows

    def summary(self) -> dict:
        return {"shape": self.shape, "dims": list(self.dims), "fill_height": self.fill_height,
                "rho": self.rho, "g": self.g, "grid": self.grid, "volume": self.volume,
                "mass": self.liquid_mass, "cg": self.cg.tolist(),
                "rigid_inertia_cg": self.rigid_inertia_cg.tolist(),
                "potential_inertia_cg": self.potential_inertia(self.cg).tolist(),
                "surface_grids": int(self.surface_grids.size), "dependent_grid": self.dependent_grid,
                "mesh": self.mesh,
                "formulation": "absolute [w; f] (ERD-form K_rr correction for an ERD point off the grid)"}


def _w_rows_at(dofs: DofTable, w_set, grids: np.ndarray, xyz: np.ndarray, what: str, grid_word: str,
               built_for: str) -> np.ndarray:
    """Rows of the w set in a structural DOF table whose grids must sit where the liquid was built."""
    w_rows = dofs.indices(w_set, what=f"merge: {what}")
    for gr, p0 in zip(grids, xyz):
        p = dofs.grid_position(int(gr))
        if np.max(np.abs(p - p0)) > 1e-9 * (1 + np.max(np.abs(p))):
            raise InputError(f"merge: {grid_word} {int(gr)} is at {p.tolist()} but the liquid was built for "
                             f"{built_for} at {p0.tolist()}")
    return w_rows


def _check_tank(who: str, shape, dims, fill_height, rho, g, n):
    """Shared input checks: returns dims (floats), tank height, fill height, rho, g, n."""
    if shape not in ("box", "cylinder"):
        raise InputError(f"{who}: shape must be 'box' or 'cylinder', got {shape!r}")
    want = 3 if shape == "box" else 2
    try:
        dims_f = [float(v) for v in dims]
    except (TypeError, ValueError):
        raise InputError(f"{who}: dims must be numbers, got {dims!r}") from None
    if len(dims_f) != want:
        raise InputError(f"{who}: dims of a {shape} must be "
                         f"{'(a, b, height)' if shape == 'box' else '(radius, height)'}, got {list(dims)}")
    names = ("dims[a]", "dims[b]", "dims[height]") if shape == "box" else ("dims[radius]", "dims[height]")
    dims_f = [_positive(nm, v, who) for nm, v in zip(names, dims_f)]
    height = dims_f[-1]
    h = _positive("fill_height", fill_height, who)
    if h > height * (1 + 1e-12):
        raise InputError(f"{who}: fill_height {h} is above the tank (height {height})")
    rho = _positive("rho (density)", rho, who)
    g = _positive("g (gravity)", g, who)
    n = _integer("n (mesh density)", DEFAULT_MESH[shape] if n is None else n, 2, who)
    return dims_f, height, h, rho, g, n


def _tank_mesh(shape: str, dims_f, h: float, n: int, rho: float, pos: np.ndarray):
    """Mesh (bottom centre at ``pos``), volume, mass, c.g., rigid inertia about the c.g. and the liquid
    section's area and centroidal second moments (A, [[Ixx, Ixy], [Ixy, Iyy]] of x^2, y^2 over the section);
    a mesh beyond what a liquid may take is refused before it is built."""
    _tank_work(shape, dims_f, h, n, 6).checked("liquid")
    if shape == "box":
        a, b = dims_f[0], dims_f[1]
        nodes, hexes, per_level = _box_mesh(a, b, h, n)
        area = a * b
        sec = np.diag([a ** 3 * b / 12, a * b ** 3 / 12])
        volume = area * h
        m = rho * volume
        I_cg = m / 12 * np.diag([b * b + h * h, a * a + h * h, a * a + b * b])
    else:
        R = dims_f[0]
        nodes, hexes, per_level = _cylinder_mesh(R, h, n)
        area = np.pi * R * R
        sec = np.diag([np.pi * R ** 4 / 4] * 2)
        volume = np.pi * R * R * h
        m = rho * volume
        I_cg = m * np.diag([(3 * R * R + h * h) / 12, (3 * R * R + h * h) / 12, R * R / 2])
    nodes = nodes + pos
    cg = pos + np.array([0.0, 0.0, h / 2])
    return nodes, hexes, per_level, volume, m, cg, I_cg, area, sec


def _motion_flux(motion, nw: int):
    """B_w[i, j] = int_wall N_i (u_j . n) dA for a wall motion field ``motion(x)`` (npts, 3, nw)."""
    def flux(nodes, wall):
        Bw = np.zeros((nodes.shape[0], nw))
        for N, x, ndA in _face_quadrature(nodes, wall):
            un = np.einsum("fkj,fk->fj", motion(x), ndA)     # (nf, nw)
            np.add.at(Bw, wall.ravel(), (N[None, :, None] * un[:, None, :]).reshape(-1, nw))
        return Bw
    return flux


def _potential_flow(nodes, hexes, per_level, z_top: float, h: float, rho: float, motion, nw: int, flux=None):
    """Condensed potential-flow mass on [w (nw wall columns); all surface points], before the volume
    constraint: M_full = rho F' H^+ F, F = [B_w  P_s S]. ``motion(x)`` (npts, 3, nw) is the wall motion of
    points x for each unit w DOF; or ``flux(nodes, wall_faces)`` gives B_w directly (a wall mesh).
    Returns M_full, B_w, S, areas, surface node indices."""
    H = _laplacian(nodes, hexes)
    faces = _boundary_faces(nodes, hexes)
    top = np.all(np.abs(nodes[faces][:, :, 2] - z_top) <= 1e-9 * max(h, 1.0), axis=1)
    surf_nodes = np.unique(faces[top])
    ns = surf_nodes.size
    spos = np.full(nodes.shape[0], -1)
    spos[surf_nodes] = np.arange(ns)
    S = np.zeros((ns, ns))
    wall = faces[~top]
    tf = spos[faces[top]]
    mesh_work(nodes, per_level, nw).checked("liquid")
    Bw = (flux or _motion_flux(motion, nw))(nodes, wall)
    for N, x, ndA in _face_quadrature(nodes, faces[top]):
        dA = ndA[:, 2]
        blk = dA[:, None, None] * np.outer(N, N)[None]
        np.add.at(S, (np.repeat(tf, 4, axis=1).ravel(), np.tile(tf, (1, 4)).ravel()), blk.ravel())
    S = 0.5 * (S + S.T)
    areas = S.sum(axis=1)
    with threadpool_limits(limits=1):
        M_full = rho * _condensed_energy(H, Bw, S, per_level, surf_nodes)
    return M_full, Bw, S, areas, surf_nodes


# elements across the smaller horizontal side (box) or radial elements (cylinder) when a tank names none
DEFAULT_MESH = {"box": 12, "cylinder": 10}
# what a liquid's potential-flow condensation may take: nodes (building the mesh takes about 19 us and 2 KB
# each) and operations (1e13: a cylinder at mesh 30, about three minutes on one core of a 2-core cloud
# machine); beyond, the mesh is refused as an input error naming its size
MAX_LIQUID_NODES = 1_000_000
MAX_CONDENSATION_OPERATIONS = 1e13
# counts beyond this (an absurd aspect ratio or size) are taken as this: refused all the same
COUNT_CAP = 1e12


@dataclass(frozen=True)
class CondensationWork:
    """What the potential-flow condensation of a liquid mesh costs (:func:`condensation_work`)."""
    nodes: int
    surface_nodes: int              # nodes per level: each level's dense blocks are this size
    levels: int
    wall_nodes: int                 # nodes on the wet walls (the bottom level and the side walls)
    wall_columns: int               # the w set's columns of F
    operations: float               # floating-point operations, about
    bytes: int                      # memory, about

    def describe(self) -> str:
        return (f"{self.nodes:,} nodes in {self.levels:,} levels of {self.surface_nodes:,}, {self.wall_columns:,} "
                f"wall columns (about {self.operations:.1e} operations and {self.bytes / 2**30:.1f} GiB)")

    @property
    def too_large(self) -> bool:
        """More nodes or operations than a liquid may take, or more memory than the budget
        (``FREEFREE_MAX_MATRIX_BYTES``, the one an input matrix has)."""
        return self.nodes > MAX_LIQUID_NODES or self.operations > MAX_CONDENSATION_OPERATIONS or \
            self.bytes > default_max_matrix_bytes()

    def checked(self, what: str) -> "CondensationWork":
        """Itself, or an InputError (over the limits) or SolverError (over the memory available)."""
        if self.too_large:
            raise InputError(f"{what}: the liquid mesh gives {self.describe()}, more than a liquid may take "
                             f"({limits_text()}); use a coarser mesh")
        check_memory(self.bytes, f"the potential-flow condensation of a liquid mesh of {self.nodes:,} nodes")
        return self


def limits_text() -> str:
    """The limits of :attr:`CondensationWork.too_large`, for a message."""
    return (f"{MAX_LIQUID_NODES:,} nodes, {MAX_CONDENSATION_OPERATIONS:.0e} operations, "
            f"{default_max_matrix_bytes() / 2**30:.1f} GiB: FREEFREE_MAX_MATRIX_BYTES")


def _work(per_level: float, levels: float, wall_nodes: float, n_wall: float) -> CondensationWork:
    """The cost of a level-by-level condensation (:func:`elements._condensed_energy`) of ``levels`` levels of
    m = ``per_level`` nodes with nw = ``n_wall`` wall columns: per level a Cholesky factor of the dense m x m
    block (m^3 / 3), solves with m + nw right-hand sides (2 m^2 (m + nw)), the next level's update
    (2 m^3 + 2 m^2 nw) and the wall block's (2 m nw^2): L (4.33 m^3 + 4 m^2 nw + 2 m nw^2); then the volume
    constraint's two dense products T' A T on the N = nw + m coordinates (4 N^3). Memory: B_w and the wall
    motion it is made from (about 4 n_nodes nw), a level's blocks and factor, and the volume constraint's
    dense N x N matrices (about 8 of them)."""
    m, L, nw = (min(float(v), COUNT_CAP) for v in (per_level, levels, n_wall))
    nodes, n_coords = m * L, m + nw
    ops = L * ((1.0 / 3.0 + 4.0) * m ** 3 + 4.0 * m * m * nw + 2.0 * m * nw * nw) + 4.0 * n_coords ** 3
    mem = 8.0 * (4.0 * nodes * nw + 4.0 * m * m + m * (m + nw) + 8.0 * n_coords ** 2)
    return CondensationWork(int(nodes), int(m), int(L), int(min(wall_nodes, COUNT_CAP)), int(nw), ops,
                            int(min(mem, 2.0 ** 62)))


def condensation_work(shape: str, dims, fill_height: float, n: int | None, n_wall: int | None = None) -> CondensationWork:
    """The cost of condensing the liquid of a tank (``shape``, ``dims``, ``fill_height``, mesh ``n`` as in
    :func:`rigid_tank_liquid`), from the mesh's counts alone, before anything is built (an extreme aspect
    ratio would make the mesh itself too large to build): :func:`_work` with the nodes per level (the free
    surface's), the levels of the graded vertical mesh and ``n_wall`` wall columns (default 6, a rigid
    tank; a wall mesh has 3 per wall node, ``wall_nodes``; a beam tank 6 per beam node in the tank). A
    cylinder's m grows as n^2, so its work as n^7."""
    dims_f, _, h, _, _, n = _check_tank("liquid", shape, dims, fill_height, 1.0, 1.0, n)
    return _tank_work(shape, dims_f, h, n, 6 if n_wall is None else n_wall)


def _tank_work(shape: str, dims_f, h: float, n: int, n_wall: int) -> CondensationWork:
    """:func:`condensation_work` of checked tank parameters (the liquid depth h, the mesh n)."""
    if shape == "box":
        a, b = float(dims_f[0]), float(dims_f[1])
        nx, ny = (max(2.0, round(min(n * side / min(a, b), COUNT_CAP))) for side in (a, b))
        per_level, perimeter, dz_top = (nx + 1) * (ny + 1), 2.0 * (nx + ny), 0.5 * min(a / nx, b / ny)
    else:
        nt = max(16, 4 * n)
        per_level, perimeter, dz_top = 1.0 + n * nt, float(nt), 0.5 * float(dims_f[0]) / n
    layers = _layers(h, dz_top)
    return _work(per_level, 1.0 + layers, per_level + perimeter * layers, n_wall)


def mesh_work(nodes: np.ndarray, per_level: int, n_wall: int) -> CondensationWork:
    """:func:`_work` of a mesh built (the nodes level-major, ``per_level`` each) with ``n_wall`` wall
    columns: checked before the wall fluxes are made."""
    levels = nodes.shape[0] // max(int(per_level), 1)
    return _work(per_level, levels, 0, n_wall)


def _layers(h: float, dz_top: float) -> float:
    """How many element layers :func:`elements._z_levels` gives a depth h (finest, dz_top, at the surface,
    growing by Z_GROWTH to at most Z_MAX_FACTOR dz_top): the growing layers (five, 8.21 dz_top in all), then
    layers of Z_MAX_FACTOR dz_top (within one of the exact count)."""
    depth = min(h / dz_top, Z_MAX_FACTOR * COUNT_CAP) if dz_top > 0 else Z_MAX_FACTOR * COUNT_CAP
    growing = np.cumsum(Z_GROWTH ** np.arange(int(np.ceil(np.log(Z_MAX_FACTOR) / np.log(Z_GROWTH)))))
    if depth <= growing[-1]:
        return float(np.searchsorted(growing, depth) + 1)
    return growing.size + np.ceil((depth - growing[-1]) / Z_MAX_FACTOR)


def _volume_constraint(M_full, K_full, c_w, areas, sxyz, axis_xy, h: float, nw: int):
    """Exact volume conservation sum A_i eta_i + c_w' w = 0: the surface point nearest the tank axis
    (largest area among equals) is eliminated. Returns M, K, independent indices, dependent index, row."""
    ns = areas.size
    horiz = np.hypot(sxyz[:, 0] - axis_xy[0], sxyz[:, 1] - axis_xy[1])
    dep = int(np.lexsort((np.arange(ns), -areas, np.round(horiz / max(h, 1e-300), 9)))[0])
    ind = np.setdiff1d(np.arange(ns), [dep])
    T = np.zeros((nw + ns, nw + ns - 1))
    T[:nw, :nw] = np.eye(nw)
    T[nw + ind, nw + np.arange(ind.size)] = 1.0
    dep_row = np.concatenate([-c_w, -areas[ind]]) / areas[dep]
    T[nw + dep] = dep_row
    M = T.T @ M_full @ T
    K = T.T @ K_full @ T
    return 0.5 * (M + M.T), 0.5 * (K + K.T), ind, dep, dep_row


def _mesh_info(nodes, hexes, ns, n):
    nn = nodes.shape[0]
    return {"nodes": int(nn), "elements": int(hexes.shape[0]), "surface_points": int(ns),
            "layers": int(round(nn / max(1, len(np.unique(np.round(nodes[:, :2], 12), axis=0)))) - 1),
            "n": n}


def rigid_tank_liquid(shape: str = "box", dims: Sequence[float] = (1.0, 1.0, 1.0), fill_height: float = 0.5,
                      rho: float = 1000.0, g: float = 9.81, position: Sequence[float] = (0.0, 0.0, 0.0),
                      n: int | None = None, grid: int = 1, first_grid: int = 1001,
                      grid_position: Sequence[float] | None = None) -> LiquidModel:
    """Liquid in a rigid closed tank riding on structural grid ``grid`` (its 6 DOF are the w set).

    shape "box": dims = (a, b, height) along x, y, z; "cylinder" (upright, flat bottom):
    dims = (radius, height). ``position`` is the tank's bottom centre, ``fill_height`` the liquid depth
    (0 < fill_height <= tank height). ``n``: elements across the smaller horizontal dimension (box,
    default 12) or radial elements (cylinder, default 10; 4n sectors); the vertical mesh is graded, finest at
    the surface. ``grid_position``: where the grid is (default: the bottom centre). Surface grids are
    numbered from ``first_grid``.
    """
    dims_f, height, h, rho, g, n = _check_tank("rigid_tank_liquid", shape, dims, fill_height, rho, g, n)
    pos = _point("position", position)
    gpos = pos.copy() if grid_position is None else _point("grid_position", grid_position)
    grid = _integer("grid", grid, 0)
    first_grid = _integer("first_grid", first_grid, 0)

    nodes, hexes, per_level, volume, m, cg, I_cg, _, _ = _tank_mesh(shape, dims_f, h, n, rho, pos)
    z_top = pos[2] + h

    # potential problem
    M_full, Bw, S, areas, surf_nodes = _potential_flow(nodes, hexes, per_level, z_top, h, rho,
                                                       lambda x: rigid_columns(x, gpos), 6)
    ns = surf_nodes.size

    # gravity potential (absolute, before the constraint)
    sxyz = nodes[surf_nodes]
    U = rigid_columns(sxyz, gpos)[:, 2, :]                 # u_z of each w column at the surface points
    K_full = np.zeros((6 + ns, 6 + ns))
    K_full[:6, :6] = rotation_gravity_stiffness(m, g, cg - gpos) - rho * g * (U.T @ S @ U)
    K_full[6:, 6:] = rho * g * S

    # exact volume conservation: sum A_i eta_i + c_w' w = 0, one surface point eliminated
    M, K, ind, dep, dep_row = _volume_constraint(M_full, K_full, Bw.sum(axis=0), areas, sxyz, pos, h, 6)

    grids = first_grid + np.arange(ns)
    dofs = DofTable(grids[ind], np.full(ind.size, 3), sxyz[ind])
    if grid in set(grids.tolist()):
        raise InputError(f"rigid_tank_liquid: the surface grids {first_grid}..{first_grid + ns - 1} include "
                         f"the tank's grid {grid}; choose first_grid above the structural grids")
    return LiquidModel(shape, tuple(dims_f), h, rho, g, pos, grid, gpos, dofs, M, K, m, volume, cg, I_cg,
                       grids, sxyz, areas, int(grids[dep]), dep_row, _mesh_info(nodes, hexes, ns, n))
