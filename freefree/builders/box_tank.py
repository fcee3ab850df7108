"""The paper's box tank (docs/method.md section 8), with rigid or flexible walls, free-free in gravity.

Closed box 0.2 x 0.2 x 0.25 m, water (1000 kg/m^3) to 0.2 m, walls 1 mm aluminium (E = 7.0e10 N/m^2,
nu = 0.3, 2700 kg/m^3), g = 9.81 m/s^2, ERD point in the middle of the bottom wall, the bottom wall's rim as
the c-set.

- rigid walls (:func:`rigid_box_tank`): the six walls as one rigid body (their mass, c.g. and inertia) on a
  grid at the bottom centre (coupling (1)); the grid's 6 DOF are the c-set;
- flexible walls (:func:`flexible_box_tank`): the six walls as flat shell quads (membrane + MITC4 bending)
  on the liquid mesh's lines below the fill height (and evenly spaced levels above it), the liquid on the
  wet nodes (coupling (3)); the translations of the bottom rim's grids are the c-set. The absolute liquid
  matrices are exact for the linear wall motion; the second-order rotation term of the hydrostatic pressure
  is added in ERD form about the ERD point, so the uncontrolled ERD K_rr is -m g h on the lateral rotations
  (-7.848 N m/rad) as for the rigid tank.

Both return a :class:`BoxTank`: the analysis model, the ERD settings and the liquid.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..analysis import ErdSettings, Model
from ..fluids import LiquidModel, box_mesh_lines, merge, rigid_tank, rigid_tank_liquid, wall_mesh_liquid
from .common import StructuralModel
from .shell import box_shell, box_shell_mesh
from .shell_kg import ShellMesh
from .tank_wall import tank_wall_prestress

A, B, HEIGHT, FILL = 0.2, 0.2, 0.25, 0.2
RHO_WATER, G = 1000.0, 9.81
E_AL, NU_AL, RHO_AL, T_WALL = 7.0e10, 0.3, 2700.0, 0.001
SURFACE_FIRST_GRID = 100_001


@dataclass
class BoxTank:
    model: Model
    erd: ErdSettings
    liquid: LiquidModel
    structure: StructuralModel
    walls: str                      # "rigid" | "flexible"


def wall_rigid_body(t: float = T_WALL, rho: float = RHO_AL) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, c.g. and inertia about the c.g. of the six thin walls (bottom centre at the origin)."""
    plates = [((0, 0, 0), (A, B, 0)), ((0, 0, HEIGHT), (A, B, 0)),
              ((A / 2, 0, HEIGHT / 2), (0, B, HEIGHT)), ((-A / 2, 0, HEIGHT / 2), (0, B, HEIGHT)),
              ((0, B / 2, HEIGHT / 2), (A, 0, HEIGHT)), ((0, -B / 2, HEIGHT / 2), (A, 0, HEIGHT))]
    masses = [rho * t * np.prod([s for s in sides if s > 0]) for _, sides in plates]
    m = float(sum(masses))
    cg = sum(mp * np.array(c, float) for mp, (c, _) in zip(masses, plates)) / m
    inertia = np.zeros((3, 3))
    for mp, (c, sides) in zip(masses, plates):
        L = np.array(sides, float)
        own = mp / 12 * np.diag([L[1] ** 2 + L[2] ** 2, L[0] ** 2 + L[2] ** 2, L[0] ** 2 + L[1] ** 2])
        r = np.array(c, float) - cg
        inertia += own + mp * (r @ r * np.eye(3) - np.outer(r, r))
    return m, cg, inertia


def rigid_box_tank(n: int = 12) -> BoxTank:
    """Rigid walls (coupling (1)): the liquid on a grid at the bottom centre carrying the walls' rigid mass."""
    liquid = rigid_tank_liquid("box", (A, B, HEIGHT), FILL, RHO_WATER, G, position=(0, 0, 0), n=n, grid=1,
                               first_grid=SURFACE_FIRST_GRID)
    mw, cgw, Iw = wall_rigid_body()
    tank = rigid_tank(liquid, mw, cgw, Iw)
    merged = merge(tank, liquid, erd_point=(0, 0, 0))
    erd = ErdSettings(point=(0, 0, 0), components=(1, 2, 3, 4, 5, 6), cset=[(1, c) for c in range(1, 7)])
    return BoxTank(merged.to_model(), erd, liquid, tank, "rigid")


def dry_levels(fill: float = FILL, height: float = HEIGHT, dz: float | None = None, n: int = 8) -> np.ndarray:
    """Wall levels above the fill height up to the lid, about as fine as the wall mesh across."""
    dz = dz or A / max(2, n)
    k = max(1, int(np.ceil((height - fill) / dz - 1e-9)))
    return np.linspace(fill, height, k + 1)[1:]


def flexible_box_tank(n: int = 8, E: float = E_AL, t: float = T_WALL, wall_prestress: bool = False) -> BoxTank:
    """Flexible shell walls (coupling (3)); ``n`` elements across the tank (liquid and walls).

    ``wall_prestress``: the walls carry the membrane prestress of the tank standing in gravity (their own
    weight and the water's hydrostatic pressure, held at the bottom: :func:`.tank_wall.tank_wall_prestress`)
    as the geometric stiffness "dead". Its work in a rigid rotation is the whole dead-load ERD K_rr, the
    liquid's -m g h (the hydrostatic lever term, here in the walls' hoop and membrane stresses, so the liquid
    is merged without ``erd_point``) and the walls' own -m_wall g z_wall."""
    x, y, z_wet = box_mesh_lines(A, B, FILL, n)
    z = np.concatenate([z_wet, dry_levels(n=n)])
    walls = box_shell(A, B, HEIGHT, x, y, z, E=E, nu=NU_AL, t=t, rho=RHO_AL)
    liquid = wall_mesh_liquid((A, B, HEIGHT), FILL, RHO_WATER, G, walls.dofs, position=(0, 0, 0), n=n,
                              first_grid=SURFACE_FIRST_GRID)
    if wall_prestress:
        mesh = ShellMesh(*box_shell_mesh(A, B, HEIGHT, x, y, z), E=E, nu=NU_AL, t=t, rho=RHO_AL)
        dead = tank_wall_prestress(mesh, acceleration=G, liquid_density=RHO_WATER, fill_height=FILL,
                                   model=walls).model.geometric_stiffness["dead"]
        merged = merge(replace(walls, geometric_stiffness={"dead": dead}), liquid)
    else:
        merged = merge(walls, liquid, erd_point=(0, 0, 0))
    xyz = walls.dofs.xyz[::6]
    grids = walls.dofs.grid[::6]
    rim = (np.abs(xyz[:, 2]) < 1e-12) & ((np.abs(np.abs(xyz[:, 0]) - A / 2) < 1e-12) |
                                          (np.abs(np.abs(xyz[:, 1]) - B / 2) < 1e-12))
    cset = [(int(gr), c) for gr in grids[rim] for c in (1, 2, 3)]
    erd = ErdSettings(point=(0, 0, 0), components=(1, 2, 3, 4, 5, 6), cset=cset)
    return BoxTank(merged.to_model(), erd, liquid, walls, "flexible")


__all__ = ["BoxTank", "rigid_box_tank", "flexible_box_tank", "wall_rigid_body", "dry_levels"]
