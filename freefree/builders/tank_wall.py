"""Prestress of a shell tank wall in flight: K^g_dead of the inertia and hydrostatic loads at n g, K^g_follower
and K^cor of the ullage pressure (docs/method.md sections 1 and 6; the element's K^g: :mod:`freefree.builders.shell_kg`).

Loads (apparent gravity a = n g along -z, as in :mod:`freefree.fluids`)
-----------------------------------------------------------------------
- inertia of the wall (dead): f = -a M X_z, the consistent mass times the rigid z translation (the wall's
  own mass rho t dA times a, along -z);
- hydrostatic pressure of the liquid (dead): p = rho_l a (h_fill - z) on the wetted quads (z < h_fill),
  zero above, evaluated at the quads' Gauss points (exact for p linear over a quad: put a mesh level at the
  fill height), pushing the wall outward. Its load stiffness (the pressure changes as the wall moves in the
  gravity field) is part of the liquid's gravity stiffness (:func:`freefree.fluids.wall_mesh_liquid`), not
  built here. Its hoop tension N_tt = p r puts the pressure's second-order work in a rigid rotation into
  K^g_dead: + m_l a h_fill / 2 on X' K^g X about a lateral axis (m_l the liquid inside; tested), the term
  that ``freefree.fluids.merge(..., erd_point=)`` adds in ERD form for a wall without K^g. With this K^g_dead
  the liquid is merged without ``erd_point`` (otherwise the term counts twice);
- thrust (dead): the reaction that balances the two on the ``support`` nodes (default: the lowest ring of
  nodes, where the tank stands on the thrust structure), as forces of least norm on their translations
  (:func:`freefree.builders.shell_kg.self_equilibrated`). Cutting the wall at a height z and balancing the
  part above gives the membrane resultants of a cylinder of radius r, wall mass per area rho t:

      N_zz(z) = -a rho t (H - z)      (the weight at n g of the wall above z over the circumference)
      N_tt(z) = p(z) r                (hoop; r the facets' distance from the axis for a faceted wall)

- ullage pressure p0 (follower): internal pressure on every quad (on a closed tank it is self-equilibrated,
  on an open wall radial); K^g_follower from its membrane resultants and K^cor
  (:func:`freefree.builders.pressure.pressure_load_stiffness`) of the same faces. For an open cylindrical wall
  the state is pure membrane (N_tt = p0 r, N_zz = 0) and (K^g_follower + K^cor) X = 0 exactly, with K^cor
  nonsymmetric.

Each case is a free-free static solve of the shell (rigid motions removed by Lagrange multipliers) after
the load is balanced (module :mod:`freefree.builders.shell_kg`).

Example: a 1 m radius aluminium wall, 2 m high, 16 facets, at 4.5 g: the axial resultant at mid-height
of the lowest row of quads is the weight of the wall above, a rho t (H - z).

>>> import numpy as np
>>> from freefree.builders.shell_kg import resultants_in_basic
>>> wall = cylinder_wall(1.0, np.linspace(0.0, 2.0, 5), 16, E=7e10, nu=0.3, t=0.003, rho=2700)
>>> pre = tank_wall_prestress(wall, acceleration=4.5 * 9.81)
>>> N = resultants_in_basic(wall, pre.dead.resultants)[:, :, 2, 2].mean(axis=1)   # N_zz per quad
>>> round(float(N[0]) / (-4.5 * 9.81 * 2700 * 0.003 * 1.75), 6)
1.0
>>> sorted(pre.model.geometric_stiffness)
['dead', 'follower']
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .common import StructuralModel
from .pressure import pressure_load_stiffness, pressure_loads, translation_dofs
from .shell_kg import (QuadGeometry, ShellMesh, StaticResultants, free_free_static, membrane_resultants,
                       quad_geometry, self_equilibrated, shell_geometric_stiffness)


def cylinder_wall(radius: float, z_levels, n_theta: int, *, E: float, nu: float, t: float, rho: float,
                  center=(0.0, 0.0)) -> ShellMesh:
    """An open upright cylindrical wall of ``n_theta`` flat facets (nodes on the radius) between the
    ``z_levels``; node k n_theta + i at angle 2 pi i / n_theta on level k. Quads have outward normals, e1
    along the hoop and e2 along z (N_xx is the hoop resultant, N_yy the axial one).

    >>> wall = cylinder_wall(1.0, [0.0, 1.0], 8, E=7e10, nu=0.3, t=0.002, rho=2700)
    >>> wall.nodes.shape, wall.quads.shape
    ((16, 3), (8, 4))
    """
    z = np.asarray(z_levels, dtype=float)
    if z.ndim != 1 or z.size < 2 or np.any(np.diff(z) <= 0) or not np.all(np.isfinite(z)):
        raise InputError("cylinder_wall: z_levels must be at least two increasing heights")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"cylinder_wall: radius must be positive, got {radius}")
    if int(n_theta) != n_theta or n_theta < 3:
        raise InputError(f"cylinder_wall: n_theta must be an integer >= 3, got {n_theta}")
    n = int(n_theta)
    th = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th)])
    nodes = np.vstack([np.column_stack([ring, np.full(n, zk)]) for zk in z])
    i, k = np.meshgrid(np.arange(n), np.arange(z.size - 1), indexing="xy")
    i, k = i.ravel(), k.ravel()
    j = (i + 1) % n
    quads = np.column_stack([k * n + i, k * n + j, (k + 1) * n + j, (k + 1) * n + i])
    return ShellMesh(nodes, quads, E=E, nu=nu, t=t, rho=rho)


def inertial_loads(model: StructuralModel, acceleration: float) -> np.ndarray:
    """-a M X_z: the d'Alembert (inertia) loads of a model accelerating at a along +z, i.e. its weight in the
    apparent gravity a along -z (6 DOF per node, translations first)."""
    ez = np.zeros(model.dofs.size)
    ez[model.dofs.component == 3] = 1.0
    return -float(acceleration) * (model.mass @ ez)


def hydrostatic_pressure(geometry: QuadGeometry, density: float, acceleration: float,
                         fill_height: float) -> np.ndarray:
    """p = rho a (h_fill - z) >= 0 at the quads' Gauss points (F x 4), zero above the fill height."""
    return np.maximum(0.0, density * acceleration * (fill_height - geometry.points[:, :, 2]))


def internal_pressure_loads(mesh: ShellMesh, pressure) -> np.ndarray:
    """Nodal loads of an internal pressure (pushing along the quads' outward normals; one value, per quad, or
    per quad and Gauss point) on the mesh's 6-DOF layout."""
    return pressure_loads(mesh.nodes, mesh.quads, -np.asarray(pressure, dtype=float), n_dof=mesh.n_dof,
                          dof_of_node=translation_dofs(len(mesh.nodes)))


def internal_pressure_load_stiffness(mesh: ShellMesh, pressure) -> sp.csr_matrix:
    """K^cor of an internal follower pressure on all the mesh's quads (outward normals), 6 DOF per node."""
    return pressure_load_stiffness(mesh.nodes, mesh.quads, -np.asarray(pressure, dtype=float), n_dof=mesh.n_dof,
                                   dof_of_node=translation_dofs(len(mesh.nodes)))


@dataclass
class TankWallPrestress:
    """``model``: the wall's K and M with ``geometric_stiffness`` {"dead", "follower"} and
    ``follower_correction`` (K^cor); ``dead`` and ``follower``: their static solves (loads, u, resultants)."""

    model: StructuralModel
    dead: StaticResultants
    follower: StaticResultants


def tank_wall_prestress(mesh: ShellMesh, *, acceleration: float, liquid_density: float = 0.0,
                        fill_height: float | None = None, ullage_pressure: float = 0.0, support=None,
                        model: StructuralModel | None = None) -> TankWallPrestress:
    """K^g_dead (wall inertia at a = n g, hydrostatic pressure of the liquid to ``fill_height``, balanced by the
    thrust on the ``support`` nodes: default the lowest nodes), K^g_follower and K^cor (``ullage_pressure`` p0
    inside the mesh) of a tank wall (module docstring). ``model``: the mesh's K and M if already built."""
    for name, v in (("acceleration", acceleration), ("liquid_density", liquid_density),
                    ("ullage_pressure", ullage_pressure)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"tank_wall_prestress: {name} must be finite and >= 0, got {v}")
    if liquid_density > 0 and fill_height is None:
        raise InputError("tank_wall_prestress: a liquid needs its fill_height")
    model = model or mesh.model()
    g = quad_geometry(mesh.nodes, mesh.quads)
    if support is None:
        z = mesh.nodes[:, 2]
        support = np.flatnonzero(z <= z.min() + 1e-9 * max(1.0, np.ptp(z)))
    f_dead = inertial_loads(model, acceleration)
    if liquid_density > 0:
        f_dead = f_dead + internal_pressure_loads(mesh, hydrostatic_pressure(g, liquid_density, acceleration,
                                                                             fill_height))
    loads = np.column_stack([self_equilibrated(mesh, f, support=support)
                             for f in (f_dead, internal_pressure_loads(mesh, ullage_pressure))])
    U = free_free_static(mesh, model.stiffness, loads)                  # one factor, both load cases
    dead, follower = (StaticResultants(loads[:, j], U[:, j], membrane_resultants(mesh, U[:, j], geometry=g))
                      for j in range(2))
    out = StructuralModel(
        model.dofs, model.mass, model.stiffness,
        geometric_stiffness={"dead": shell_geometric_stiffness(mesh, dead.resultants, geometry=g),
                             "follower": shell_geometric_stiffness(mesh, follower.resultants, geometry=g)},
        follower_correction=internal_pressure_load_stiffness(mesh, ullage_pressure),
        description=f"{model.description}; prestress at a = {acceleration} m/s^2, liquid rho = {liquid_density} "
                    f"to {fill_height}, ullage pressure {ullage_pressure} Pa")
    return TankWallPrestress(out, dead, follower)


__all__ = ["cylinder_wall", "inertial_loads", "hydrostatic_pressure", "internal_pressure_loads",
           "internal_pressure_load_stiffness", "TankWallPrestress", "tank_wall_prestress"]
