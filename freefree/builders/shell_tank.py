"""A closed cylindrical shell tank for a launcher core stage: a faceted wall of flat shell quads between two
flat (sandwich) bulkheads, meshed so that its liquid sits on the wall mesh (coupling (3),
:func:`freefree.fluids.wall_mesh_liquid`), and its prestress in flight (docs/method.md sections 1 and 6).

Mesh (:func:`closed_tank_mesh`)
-------------------------------
The liquid of :func:`freefree.fluids.wall_mesh_liquid` (shape "cylinder", ``n`` radial elements, n_t = max(16,
4 n) sectors) needs structural grids at its wall nodes (:func:`freefree.fluids.liquid_wall_points`): the
bottom's polar grid (centre, rings at r_k = R s k / n) and the side wall's levels up to the fill height, on
the polygon of radius R s, s = sqrt(2 pi / (n_t sin(2 pi / n_t))) (the polygon's area is pi R^2, so the
liquid's mass is exact). The tank's mesh has exactly these nodes below the fill height, further wall levels
up to the tank's top (at most ``dz_max`` apart), optional levels at given distances from both bulkheads
(``edge_rows``: the wall bends at the junction with a flat bulkhead over a length of about sqrt(R t), which
rows of a metre cannot follow) and a top bulkhead with the bottom's polar grid. Bulkhead
quads between rings k and k + 1 are the trapezoids of the polar grid; round the centre, quads (centre,
ring-1 nodes 2 j, 2 j + 1, 2 j + 2) (flat and convex: no collapsed quads). Every quad's normal points out of
the tank. The wall and the bulkheads may be of different materials (a bulkhead: a sandwich as an equivalent
homogeneous plate, :func:`sandwich_plate`).

Prestress (:func:`closed_tank_prestress`)
----------------------------------------
Apparent gravity a = n g along -z. Dead loads (K^g_dead):

- the tank's inertia f = -a M X_z;
- the hydrostatic pressure p = rho_l a (z_fill - z) >= 0 on the wetted quads (the bottom bulkhead and the
  wall below the fill height), pushing outward; its resultant on the bottom is rho_l a h_fill pi R^2 = m_l a,
  the liquid's weight;
- ``top_force`` N_top: the compression of the structure above (its axial force just above the tank top),
  entering at the top ring as equal forces -N_top / n_t along z;
- the thrust's reaction that balances these on the bottom ring (least-norm forces on its translations,
  :func:`freefree.builders.shell_kg.self_equilibrated`): the compression of the structure below.

Cutting the wall at a height z then gives N_zz = -(N_top + a m_above(z)) / (2 pi r) on average, with
m_above the tank structure above z (the liquid's weight goes straight from the bottom bulkhead to the
bottom ring), and the hoop resultant N_tt = p r. Follower load (K^g_follower, K^cor): the ullage pressure p0
on every quad (liquid transmits it to the wetted walls); on the closed tank it is self-equilibrated and K^cor
is symmetric. Wall: N_tt = p0 r, N_zz = p0 pi R^2 / (2 pi r).

Both are free-free static solves of the tank (:func:`freefree.builders.shell_kg.free_free_static`, one
factor), K^g = sum over the materials of int G' N G dA (:func:`freefree.builders.shell_kg.shell_geometric_stiffness`
with each material's membrane resultants N = D_m eps). The bulkheads are flat, so they carry their pressure by
bending: the membrane K^g misses the prestress of those transverse-shear forces f^s and
(K^g_follower + K^cor) X_theta = -theta x f^s there (README, "Shell walls under flight loads"). The forces
f^s of one flat bulkhead lie in its plane and are self-equilibrated, so their work in a lateral rotation,
sum_i z_i f^s_z,i = z_b sum_i f^s_z,i, is zero: the residual does not reach X'(K^g + K^cor)X.

Example: a small closed tank (R 1 m, 3 m high) filled to 1 m: 16 sectors, the liquid's wall points are grids.

>>> tank = closed_tank_mesh(ClosedTank("t", z_bottom=0.0, height=3.0, fill=1.0, liquid_density=1000.0,
...                                    ullage_pressure=1e5), n=2)
>>> tank.n_sectors, len(tank.bottom_ring), bool(tank.bulkhead_quads.shape[0] == 2 * (8 + 16))
(16, 16, True)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..erd import rigid_body_vectors
from ..errors import InputError
from ..fluids import liquid_wall_points
from ..formats.drawing import Drawing
from .common import StructuralModel
from .pressure import translation_dofs
from .shell import shell_mesh
from .shell_kg import (ShellMesh, StaticResultants, free_free_static, membrane_resultants, quad_geometry,
                       self_equilibrated, shell_geometric_stiffness)
from .tank_wall import hydrostatic_pressure, inertial_loads, internal_pressure_load_stiffness, internal_pressure_loads


@dataclass(frozen=True)
class Material:
    """A shell material: Young's modulus, Poisson's ratio, thickness and density (SI)."""

    E: float
    nu: float
    t: float
    rho: float


def sandwich_plate(face_E: float, face_t: float, core_h: float, face_rho: float, core_rho: float,
                   nu: float = 0.3) -> Material:
    """A sandwich (two faces of thickness t_f on a core of height h) as the equivalent homogeneous plate with
    the same membrane stiffness, bending stiffness and mass per area:

        E t = 2 E_f t_f,   E t^3 / 12 = E_f t_f d^2 / 2  (d = h + t_f, the faces' distance),
        rho t = 2 rho_f t_f + rho_c h   ->   t = sqrt(3) d,  E = 2 E_f t_f / t,  rho = (2 rho_f t_f + rho_c h) / t

    >>> m = sandwich_plate(7e10, 0.002, 0.15, 2700.0, 50.0)
    >>> round(m.E * m.t ** 3 / 12 / (7e10 * 0.002 * 0.152 ** 2 / 2), 12), round(m.rho * m.t, 6), round(m.t, 4)
    (1.0, 18.3, 0.2633)
    """
    d = core_h + face_t
    t = np.sqrt(3.0) * d
    rho = (2 * face_rho * face_t + core_rho * core_h) / t
    return Material(float(2 * face_E * face_t / t), nu, float(t), float(rho))


@dataclass(frozen=True)
class ClosedTank:
    """A tank's data: bottom height, height, fill height above the bottom, liquid density, ullage pressure,
    radius R (the liquid's; the wall polygon's vertices are at R s), wall and bulkhead materials."""

    name: str
    z_bottom: float
    height: float
    fill: float
    liquid_density: float
    ullage_pressure: float
    radius: float = 1.0
    wall: Material = Material(7.0e10, 0.3, 0.006, 2700.0)
    bulkhead: Material = Material(7.0e10, 0.3, 0.006, 2700.0)
    first_grid: int = 1


@dataclass
class TankMesh:
    """The mesh of :func:`closed_tank_mesh`: nodes (grids ``first_grid`` + index), the wall and bulkhead quads
    (outward normals), the bottom and top rings (node indices, the wall's ends), the bottom centre node."""

    tank: ClosedTank
    nodes: np.ndarray
    wall_quads: np.ndarray
    bulkhead_quads: np.ndarray
    bottom_ring: np.ndarray
    top_ring: np.ndarray
    n_sectors: int
    n_radial: int
    wall_radius: float

    @property
    def grids(self) -> np.ndarray:
        return self.tank.first_grid + np.arange(len(self.nodes))

    @property
    def quads(self) -> np.ndarray:
        return np.vstack([self.wall_quads, self.bulkhead_quads])

    def shell_meshes(self) -> tuple[ShellMesh, ShellMesh]:
        """(wall, bulkheads) as :class:`ShellMesh` on all the tank's nodes (each with its material)."""
        w, b = self.tank.wall, self.tank.bulkhead
        return (ShellMesh(self.nodes, self.wall_quads, E=w.E, nu=w.nu, t=w.t, rho=w.rho),
                ShellMesh(self.nodes, self.bulkhead_quads, E=b.E, nu=b.nu, t=b.t, rho=b.rho))

    def model(self) -> StructuralModel:
        """K and M of the wall and the bulkheads (6 DOF per node, grids ``grids``)."""
        parts = [shell_mesh(m.nodes, m.quads, E=m.E, nu=m.nu, t=m.t, rho=m.rho, grids=self.grids)
                 for m in self.shell_meshes()]
        return StructuralModel(parts[0].dofs, (parts[0].mass + parts[1].mass).tocsr(),
                               (parts[0].stiffness + parts[1].stiffness).tocsr(),
                               description=f"closed shell tank {self.tank.name}: {len(self.wall_quads)} wall and "
                                           f"{len(self.bulkhead_quads)} bulkhead quads",
                               drawing=Drawing.of(self.grids[self.quads]))


def closed_tank_mesh(tank: ClosedTank, n: int = 2, dz_max: float = 1.5, edge_rows: tuple = ()) -> TankMesh:
    """The tank's mesh (module docstring) for a liquid of ``n`` radial elements; wall levels above the fill
    at most ``dz_max`` apart; further levels at the distances ``edge_rows`` from both bulkheads (for the
    bending at the wall-bulkhead junctions)."""
    if not (0 < tank.fill < tank.height):
        raise InputError(f"tank {tank.name}: the fill height must be between 0 and the height {tank.height}, "
                         f"got {tank.fill}")
    nt = max(16, 4 * int(n))
    scale = np.sqrt(2 * np.pi / (nt * np.sin(2 * np.pi / nt)))
    Rw = tank.radius * scale
    zb, zt = float(tank.z_bottom), float(tank.z_bottom + tank.height)
    pts = liquid_wall_points("cylinder", (tank.radius, tank.height), tank.fill, n, position=(0.0, 0.0, zb))
    z_liquid = np.unique(np.round(pts[:, 2], 9))
    k_above = int(np.ceil((zt - z_liquid[-1]) / dz_max - 1e-9))
    levels = np.concatenate([z_liquid, np.linspace(z_liquid[-1], zt, k_above + 1)[1:]])
    edges = np.concatenate([zb + np.asarray(edge_rows, float), zt - np.asarray(edge_rows, float)])
    levels = np.unique(np.round(np.concatenate([levels, edges[(edges > zb) & (edges < zt)]]), 9))
    th = 2 * np.pi * np.arange(nt) / nt
    index: dict = {}
    nodes: list = []

    def node(p) -> int:
        key = tuple(np.round(np.asarray(p) * 1e7).astype(np.int64))
        if key not in index:
            index[key] = len(nodes)
            nodes.append(np.asarray(p, dtype=float))
        return index[key]

    def ring(r, z):
        return [node((r * np.cos(t), r * np.sin(t), z)) for t in th]

    def oriented(q, outward):
        P = np.array([nodes[k] for k in q])
        return q if np.cross(P[2] - P[0], P[3] - P[1]) @ outward(P.mean(axis=0)) > 0 else q[::-1]

    def bulkhead(z, sign):
        centre = node((0.0, 0.0, z))
        rings = [ring(Rw * k / n, z) for k in range(1, n + 1)]
        out = [oriented([centre, rings[0][2 * j], rings[0][2 * j + 1], rings[0][(2 * j + 2) % nt]],
                        lambda c: np.array([0.0, 0.0, sign])) for j in range(nt // 2)]
        for a, b in zip(rings[:-1], rings[1:]):
            out += [oriented([a[i], b[i], b[(i + 1) % nt], a[(i + 1) % nt]], lambda c: np.array([0.0, 0.0, sign]))
                    for i in range(nt)]
        return out

    wall_rings = [ring(Rw, z) for z in levels]
    radial = lambda c: np.array([c[0], c[1], 0.0])          # noqa: E731
    wall = [oriented([a[i], a[(i + 1) % nt], b[(i + 1) % nt], b[i]], radial)
            for a, b in zip(wall_rings[:-1], wall_rings[1:]) for i in range(nt)]
    bulk = bulkhead(zb, -1.0) + bulkhead(zt, 1.0)
    return TankMesh(tank, np.array(nodes), np.array(wall, dtype=np.int64), np.array(bulk, dtype=np.int64),
                    np.array(wall_rings[0]), np.array(wall_rings[-1]), nt, int(n), float(Rw))


@dataclass
class TankPrestress:
    """``model``: the tank's K and M with ``geometric_stiffness`` {"dead", "follower"} and
    ``follower_correction`` (K^cor of the ullage pressure); ``dead`` and ``follower``: their static solves."""

    model: StructuralModel
    dead: StaticResultants
    follower: StaticResultants
    info: dict = field(default_factory=dict)


def closed_tank_prestress(mesh: TankMesh, acceleration: float, top_force: float = 0.0,
                          model: StructuralModel | None = None) -> TankPrestress:
    """K^g_dead (inertia at a, hydrostatic pressure, the compression ``top_force`` of the structure above,
    balanced on the bottom ring), K^g_follower and K^cor (the ullage pressure) of a closed tank (module
    docstring)."""
    tank = mesh.tank
    a = float(acceleration)
    model = model or mesh.model()
    whole = ShellMesh(mesh.nodes, mesh.quads, E=tank.wall.E, nu=tank.wall.nu, t=tank.wall.t, rho=tank.wall.rho)
    g = quad_geometry(mesh.nodes, mesh.quads)
    p_h = hydrostatic_pressure(g, tank.liquid_density, a, tank.z_bottom + tank.fill)
    f_dead = inertial_loads(model, a) + internal_pressure_loads(whole, p_h)
    f_dead[translation_dofs(len(mesh.nodes))[mesh.top_ring, 2]] -= float(top_force) / len(mesh.top_ring)
    loads = np.column_stack([self_equilibrated(whole, f, support=mesh.bottom_ring)
                             for f in (f_dead, internal_pressure_loads(whole, tank.ullage_pressure))])
    U = free_free_static(whole, model.stiffness, loads)
    parts = mesh.shell_meshes()
    solves, KG = [], []
    for j in range(2):
        N = [membrane_resultants(m, U[:, j]) for m in parts]
        KG.append((shell_geometric_stiffness(parts[0], N[0]) + shell_geometric_stiffness(parts[1], N[1])).tocsr())
        solves.append(StaticResultants(loads[:, j], U[:, j], np.vstack(N)))
    out = StructuralModel(model.dofs, model.mass, model.stiffness, {"dead": KG[0], "follower": KG[1]},
                          follower_correction=internal_pressure_load_stiffness(whole, tank.ullage_pressure),
                          description=f"{model.description}; a = {a} m/s^2, top force {top_force} N, ullage "
                                      f"{tank.ullage_pressure} Pa", drawing=model.drawing)
    zb = translation_dofs(len(mesh.nodes))[mesh.bottom_ring, 2]
    thrust = float((loads[zb, 0] - f_dead[zb]).sum())           # the balancing force on the bottom ring (up)
    return TankPrestress(out, solves[0], solves[1], {"bottom_thrust": thrust, "top_force": float(top_force)})


def tank_rigid_mass(model: StructuralModel) -> tuple[float, np.ndarray]:
    """Mass and c.g. of a structural model from its rigid-body mass (translations of X about the origin)."""
    X = rigid_body_vectors(model.dofs, (0.0, 0.0, 0.0)).toarray()
    mrr = X.T @ (model.mass @ X)
    m = float(mrr[0, 0])
    # (X'MX)[t_j, rot_k] = m (e_k x r_cg)_j: [y, theta_z] = m x, [z, theta_x] = m y, [x, theta_y] = m z
    return m, np.array([mrr[1, 5], mrr[2, 3], mrr[0, 4]]) / m


__all__ = ["Material", "sandwich_plate", "ClosedTank", "TankMesh", "closed_tank_mesh", "TankPrestress",
           "closed_tank_prestress", "tank_rigid_mass"]
