"""A generic launcher whose core-stage tanks are shells: closed cylindrical LOX and LH2 tanks of flat shell quads
with their liquids on the wall meshes (coupling (3)), beam skirts and intertank, two strap-on boosters
attached at two stations, the upper composite and a Craig-Bampton payload on its interface ring, in flight
at thrust/mass = 4.5 g with the tanks pressurised (docs/method.md sections 1, 6, 7 and 8).

It reuses :mod:`freefree.builders.launcher` (boosters and their load path, stiff arms, the upper composite's
masses, the payload) and replaces the core's tank sections by :mod:`freefree.builders.shell_tank` tanks.

Load path and prestress (dead loads, case "dead")
-------------------------------------------------
The core is a stick of stations z_j (beam nodes) with node masses m_j; each tank's structure and liquid
enter as load-only masses at its bottom station (their weight reaches the stick there). With the core
thrust T_c at z = 0 and the boosters' net forces 2 P at the forward attachment (P = T_b - m_b a,
:func:`freefree.builders.axial_loads.booster_axial_forces`), the axial force of the stick is

    N(z) = a (mass above z) - (external forces applied above z)          (compression > 0)

(:func:`freefree.builders.axial_loads.axial_force_distribution`); the beams (aft skirt, intertank, forward skirt
and upper composite) carry it with K^g_dead = K^g(N_e). A tank carries N_top, what the beam node at its top
station puts into its top ring (the stick's N just below that station: the compression above plus that node's
weight), from its top ring down to its bottom ring, plus its own inertia and the hydrostatic pressure of its
liquid (:func:`freefree.builders.shell_tank.closed_tank_prestress`): its K^g_dead comes from the membrane
resultants of that static solve. Boosters and payload as in :mod:`freefree.builders.launcher`. Dead loads
keep their direction, so K^g_dead gives the pendulum term; about the ERD point p0 = 0 with all thrust at
z = 0 the exact value for each lateral rotation is

    K_rr(theta_x) = K_rr(theta_y) = sum_i T_i z_Ti - m a z_cg = -m a z_cg                (section 6)

The tank walls' K^g_dead holds the hydrostatic hoop term (+ m_l a h_fill / 2), which with the liquid's own
gravity stiffness makes up the liquid's share, so the liquids are merged without ``erd_point``
(:func:`freefree.fluids.merge`; with it the lever arm would count twice).

Pressure (follower, case "follower" + "follower_correction")
------------------------------------------------------------
Ullage pressures p0 (LH2 2.0 bar, LOX 3.0 bar) on every quad of each closed tank: K^g_follower of the
membrane resultants (hoop p0 r, axial p0 R^2 / 2) and K^cor of the follower pressure (symmetric on a closed
tank). Self-equilibrated and turning with the structure, so X'(K^g_follower + K^cor)X = 0; (K^g_follower +
K^cor) X itself keeps the flat bulkheads' transverse-shear part (:mod:`freefree.builders.shell_tank`).

Connections
-----------
Each tank end ring is tied to the beam node on the axis at its height by a spider of stiff arms on the
ring grids' translations (:func:`freefree.builders.launcher.stiff_connection`, components 1-3): a stiff
frame that keeps the ring plane and round. The arms carry the axial force across the radius without K^g;
their rigid-rotation residuals cancel over the symmetric ring. Boosters: aft attachment at z = 2 m (the LH2
tank's bottom station, lateral x, y), forward at z = 21 m (the intertank top, x, y, z and rz: it carries the
boosters' thrust).

Inputs (SI; the module constants). Chosen as plausible for a generic heavy launcher, not fitted to any
published response; the payload and the upper composite are stiffer than the stick example's so that the
payload's coupled lateral mode falls in the booster-oscillation band (30-54 Hz):

| part | item | value |
|---|---|---|
| aft skirt (grids 1..3) | z = 0..2 m, 2 elements, R 2.7 m, Al t_eq 6 mm, 400 kg/m | engine 2.5 t at z = 0 |
| LH2 tank (grids 10001..) | z = 2..20 m, liquid radius 2.6 m, 16 facets (vertices at 2.634 m) | fill 9 m, 71 kg/m^3, 2 bar |
| intertank (grids 21, 22) | z = 20..21 m, 1 element, R 2.7 m, Al t_eq 6 mm | 600 kg/m |
| LOX tank (grids 20001..) | z = 21..27 m, the same section | fill 3 m, 1141 kg/m^3, 3 bar |
| tank walls | aluminium, smeared stiffeners | E 7.0e10 Pa, nu 0.3, t 6 mm, 2700 kg/m^3 |
| bulkheads (flat) | sandwich: 2 x 2 mm Al faces, 150 mm core of 50 kg/m^3 | the equivalent plate (sandwich_plate) |
| forward skirt (grids 28..31) | z = 27..30 m, Al t_eq 6 mm | 300 kg/m |
| upper composite (grids 31..37) | z = 30..36 m, Al t_eq 8 mm (``T_UPPER``), 250 kg/m | 15 t at 32 m, 1.5 t at 35 m |
| boosters (grids 101..131, 201..231) | x = +-4.6 m, z = 0..30 m, 30 elements | as freefree.builders.launcher |
| payload (``SHELL_PAYLOAD``) | 4 Al struts 8e-3 m^2, 0.5 m; tube R 0.8 m x 8 mm, 2.4 m | 2 t at 0.6 m, 2.4 t at 1.8 m |
| payload, fixed at the ring | first lateral pair 42.0 Hz (the stick example's: 9.7 Hz), 4.8 t | CB on the ring |

Damping (``DAMPING_TABLE``, for the job's Craig-Bampton reductions: viscous modal damping of every kept mode,
zeta(f) interpolated at its fixed-interface frequency): 0.5 % for the sloshing (below 2 Hz), 1 % at 5 Hz rising
to 1.5 % at 60 Hz for the structure. ERD point (0, 0, 0) (the core engine); c-set: grid 1 components 1, 2, 3,
6 and grid 37 components 1, 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..analysis import ErdSettings, Model
from ..assembly import Assembly, Substructure, assemble
from ..fluids import MergedModel, merge, wall_mesh_liquid
from ..formats.drawing import Drawing
from ..substructures import ReduceSettings, SubstructureInput, interface_force_otm
from .axial_loads import _node_at
from .beam3d import beam3d
from .launcher import (ATTACH_FWD, BOOSTER_FIRST, CORE_ENGINE, CORE_THRUST, E_AL, EQUIPMENT_BAY, G0, G_AL, G_LOAD,
                       MU_UPPER, N_BOOSTERS, PAYLOAD_CUTOFF_HZ, R_CORE, RING_GRIDS, T_CORE, UPPER_STAGE, Payload,
                       PayloadDesign, _lumped_grids, _lumped_node_masses, _sub, _with_follower,
                       booster_load_path, booster_parts, chain_drawing, payload_cb, stiff_connection, tube)
from .shell_tank import (ClosedTank, Material, TankMesh, closed_tank_mesh, closed_tank_prestress,
                         sandwich_plate, tank_rigid_mass)

R_TANK = 2.6
WALL = Material(E_AL, 0.3, 0.006, 2700.0)
BULKHEAD = sandwich_plate(E_AL, 0.002, 0.15, 2700.0, 50.0)
LH2_TANK = ClosedTank("LH2", z_bottom=2.0, height=18.0, fill=9.0, liquid_density=71.0, ullage_pressure=2.0e5,
                      radius=R_TANK, wall=WALL, bulkhead=BULKHEAD, first_grid=10001)
LOX_TANK = ClosedTank("LOX", z_bottom=21.0, height=6.0, fill=3.0, liquid_density=1141.0, ullage_pressure=3.0e5,
                      radius=R_TANK, wall=WALL, bulkhead=BULKHEAD, first_grid=20001)
SURFACE_FIRST = {"LH2": 16001, "LOX": 26001}
EDGE_ROWS = (0.1, 0.3, 0.6)         # wall levels at these distances from each bulkhead (junction bending)
# a compact, stiff payload (module docstring): four aluminium struts of 8e-3 m^2, 0.5 m high, a 1.6 m diameter
# central tube of 8 mm and the launcher example's two lumped masses at 0.6 and 1.8 m up the 2.4 m tube
SHELL_PAYLOAD = PayloadDesign(leg={"E": E_AL, "G": G_AL, "A": 8.0e-3, "I": 6.0e-5, "mu": 8.0e-3 * 2700.0},
                              leg_height=0.5, length=2.4, elements=4, radius=0.8, t=0.008, mu=150.0,
                              masses={0.6: (2000.0, 800.0, 800.0, 900.0), 1.8: (2400.0, 1500.0, 1500.0, 1200.0)})

# viscous modal damping of both parts' fixed-interface modes, zeta(f) at each mode's frequency: 0.5 % for the
# sloshing (the vehicle's fluid modes lie below 2 Hz), 1 % at 5 Hz rising to 1.5 % at 60 Hz for the structure
DAMPING_TABLE = ((0.0, 0.005), (5.0, 0.01), (60.0, 0.015))

# beam segments of the core: (name, first grid, z stations, mass per length)
AFT_SKIRT = ("aft skirt", 1, (0.0, 1.0, 2.0), 400.0)
INTERTANK = ("intertank", 21, (20.0, 21.0), 600.0)
FORWARD = ("forward skirt + upper composite", 28, tuple(float(z) for z in range(27, 37)), None)
MU_FORWARD_SKIRT = 300.0
T_UPPER = 0.008                     # the upper composite's equivalent skin (the stick example's: 4 mm)
ATTACH_AFT_SHELL = 2.0
BOOSTER_ELEMENTS_SHELL = 30
TOP_GRID = 37


@dataclass
class ShellLauncher:
    """What :func:`shell_launcher` builds: ``model`` (the wet launcher with the payload's CB model, every
    prestress case), the tanks' meshes and prestress, the liquids, the axial forces, masses and thrusts."""

    model: Model
    merged: MergedModel
    dry: Assembly
    erd: ErdSettings
    payload: Payload
    tanks: dict                     # name -> TankMesh
    prestress: dict                 # name -> TankPrestress
    liquids: dict                   # name -> WallMeshLiquidModel
    axial: dict                     # "core", "booster +x", "booster -x" -> AxialForces
    acceleration: float
    thrust: dict                    # name -> (thrust, z)
    component_masses: dict          # name -> kg
    cg: np.ndarray
    booster_tops: tuple
    info: dict = field(default_factory=dict)

    @property
    def total_mass(self) -> float:
        return float(sum(self.component_masses.values()))

    def exact_dead_load_alpha(self) -> float:
        """sum_i T_i z_Ti - m a z_cg: the dead-load pendulum term about the ERD point (0, 0, 0)."""
        return float(sum(T * z for T, z in self.thrust.values()) - self.total_mass * self.acceleration * self.cg[2])

    def vehicle_reduce(self, cutoff_hz: float = 100.0, n_modes: int | None = None,
                       damping_table=DAMPING_TABLE) -> ReduceSettings:
        """CB settings of the vehicle: its boundary is the payload ring, the c-set grids (engine, top) and
        the booster tops (the excitation), every DOF of those grids; fixed-interface modes below
        ``cutoff_hz`` (at most ``n_modes``), damped by ``damping_table`` (zeta at each mode's frequency)."""
        grids = [self.erd.cset[0][0], TOP_GRID, *self.booster_tops, *RING_GRIDS]
        return ReduceSettings(boundary=[(g, c) for g in grids for c in range(1, 7)], n_modes=n_modes,
                              cutoff_hz=cutoff_hz, damping_table=damping_table, reference_point=(0.0, 0.0, 0.0))

    def substructure_inputs(self, vehicle_reduce: ReduceSettings | None = None,
                            damping_table=DAMPING_TABLE) -> list[SubstructureInput]:
        """"vehicle" (the wet launcher without the payload; full, with its fluid set, reduced in the job with
        ``vehicle_reduce``) and "payload" (full, with its CB settings, its modes damped by ``damping_table``)."""
        v = self.merged_vehicle()
        full = self.payload.full
        pr = replace(self.payload.reduce, damping=None, damping_table=damping_table)
        return [SubstructureInput("vehicle", v.dofs, v.stiffness, v.mass,
                                  {**v.geometric_stiffness, "follower_correction": v.follower_correction},
                                  fluid_set=list(v.fluid_set), reduce=vehicle_reduce),
                SubstructureInput("payload", full.dofs, full.K, full.M, {"dead": full.extra["dead"]}, reduce=pr)]

    def merged_vehicle(self) -> MergedModel:
        return merge(_with_follower(assemble(self.info["vehicle_parts"]), "shell launcher without payload, dry"),
                     list(self.liquids.values()))

    def drawings(self) -> dict[str, Drawing]:
        """"vehicle": the beams and arms as lines, the tanks' quads; "payload": its beams and arms."""
        rows = [list(r[r >= 0]) for r in chain_drawing(self.info["beam_parts"]).elements]
        for mesh in self.tanks.values():
            rows += mesh.grids[mesh.quads].tolist()
        return {"vehicle": Drawing.of(rows), "payload": chain_drawing(self.payload.full.substructures.values())}

    def interface_force_otm(self, prestress: Sequence[str] = ()) -> dict:
        """OTM rows of the payload interface force Fx on ``model``
        (:func:`freefree.substructures.interface_force_otm`)."""
        return interface_force_otm(self.dry, "payload", self.model.dofs.size, 1, prestress=prestress)


def spider(centre_grid: int, centre_xyz, mesh: TankMesh, ring: np.ndarray, name: str) -> list[Substructure]:
    """Stiff arms from a beam node to each grid of a tank's end ring (translations 1-3)."""
    return [_sub(f"{name} {int(g)}", stiff_connection(centre_grid, centre_xyz, int(g), p, (1, 2, 3)))
            for g, p in zip(mesh.grids[ring], mesh.nodes[ring])]


def _core_segments() -> list[tuple]:
    """The core's beam segments: (name, first grid, stations z, mass per element, lumped masses by z)."""
    out = []
    for name, first, z, mu in (AFT_SKIRT, INTERTANK, FORWARD):
        z = np.asarray(z)
        mu_e = np.where(z[:-1] < 30.0, MU_FORWARD_SKIRT, MU_UPPER) if mu is None else np.full(z.size - 1, mu)
        lumped = {0.0: CORE_ENGINE} if first == AFT_SKIRT[1] else \
            {UPPER_STAGE[0]: UPPER_STAGE[1], EQUIPMENT_BAY[0]: EQUIPMENT_BAY[1]} if first == FORWARD[1] else {}
        out.append((name, first, z, mu_e, lumped))
    return out


def shell_launcher(*, g_load: float = G_LOAD, g0: float = G0, fluid_mesh: int = 2,
                   payload_cutoff_hz: float = PAYLOAD_CUTOFF_HZ, tanks: Sequence[ClosedTank] = (LH2_TANK, LOX_TANK),
                   dz_max: float = 1.5, payload: PayloadDesign = SHELL_PAYLOAD) -> ShellLauncher:
    """Build the launcher of the module docstring for thrust/mass = ``g_load`` g0 (``fluid_mesh``: the
    liquids' radial elements; the tank walls follow it, 4 fluid_mesh sectors but at least 16)."""
    a = float(g_load) * float(g0)
    meshes = {t.name: closed_tank_mesh(t, n=fluid_mesh, dz_max=dz_max, edge_rows=EDGE_ROWS) for t in tanks}
    models = {k: m.model() for k, m in meshes.items()}
    liquids = {k: wall_mesh_liquid((m.tank.radius, m.tank.height), m.tank.fill, m.tank.liquid_density, a,
                                   models[k].dofs, position=(0.0, 0.0, m.tank.z_bottom), n=fluid_mesh,
                                   first_grid=SURFACE_FIRST.get(k, m.tank.first_grid + 6000), shape="cylinder")
               for k, m in meshes.items()}
    tank_struct = {k: tank_rigid_mass(models[k]) for k in meshes}      # (mass, c.g.) of the tank structure
    payload = payload_cb(a, 36.0, cutoff_hz=payload_cutoff_hz, design=payload)

    # the core's stick: beam node masses; tanks (structure + liquid) and payload as load-only masses
    segs = _core_segments()
    z_all = np.concatenate([s[2] for s in segs])
    m_beam = np.concatenate([_lumped_node_masses(s[2], s[3], s[4]) for s in segs])
    load = m_beam.copy()
    for k, mesh in meshes.items():
        load[_node_at(z_all, mesh.tank.z_bottom, "tank bottom")] += tank_struct[k][0] + liquids[k].liquid_mass
    load[-1] += payload.mass
    # boosters: thrust from the g-load condition, net force P into the core at the forward attachment
    bl = booster_load_path(z_all, load, a, elements=BOOSTER_ELEMENTS_SHELL, attach=(ATTACH_AFT_SHELL, ATTACH_FWD))
    stick = bl.core

    # beams: each segment with its elements' N (the stick's elements between its stations)
    beam_parts = []
    node_of = {}
    for name, first, z, mu_e, lumped in segs:
        i0 = _node_at(z_all, z[0], name)
        N_e = stick.compression[i0:i0 + z.size - 1]
        upper = z[:-1] >= 30.0
        props = {k: np.where(upper, tube(R_CORE, T_UPPER)[k], tube(R_CORE, T_CORE)[k]) for k in ("A", "Iy", "Iz", "J")}
        nodes = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        beam = beam3d(nodes=nodes, E=E_AL, G=G_AL, mass_per_length=mu_e, compression=N_e, first_grid=first,
                      lumped_masses=_lumped_grids(z, first, lumped), **props)
        beam_parts.append(_sub(name, beam))
        node_of.update({float(zk): first + j for j, zk in enumerate(z)})

    # tanks: K^g_dead with the force the beam node at the tank's top puts into its top ring (the stick's N just
    # below that station: what comes down from above plus the weight of that node's mass), spiders to the beam
    # nodes at its ends
    prestress, by_tank = {}, {}               # by_tank: name -> the tank's shell and its two spiders
    for k, mesh in meshes.items():
        zb, zt = mesh.tank.z_bottom, mesh.tank.z_bottom + mesh.tank.height
        pre = closed_tank_prestress(mesh, a, top_force=stick.at(zt - 1e-6), model=models[k])
        prestress[k] = pre
        m = pre.model
        by_tank[k] = [Substructure(name=f"{k} tank", K=m.stiffness, M=m.mass, dofs=m.dofs,
                                   extra={"dead": m.geometric_stiffness["dead"],
                                          "follower": m.geometric_stiffness["follower"],
                                          "follower_correction": m.follower_correction}),
                      *spider(node_of[zb], (0.0, 0.0, zb), mesh, mesh.bottom_ring, f"{k} bottom spider"),
                      *spider(node_of[zt], (0.0, 0.0, zt), mesh, mesh.top_ring, f"{k} top spider")]
    tank_parts = [p for parts in by_tank.values() for p in parts]

    axial = {"core": stick}
    booster_list, names = booster_parts(bl, node_of)
    axial.update({name: bl.forces for name in names})
    tops = [first + BOOSTER_ELEMENTS_SHELL for first in BOOSTER_FIRST]
    ring_arms = [_sub(f"ring arm {g}", stiff_connection(TOP_GRID, (0.0, 0.0, 36.0), g, p))
                 for g, p in payload.ring_xyz.items()]
    vehicle_parts = beam_parts + tank_parts + booster_list + ring_arms
    dry = assemble(vehicle_parts + [Substructure(name="payload", cb=payload.cb)])
    merged = merge(_with_follower(dry, "shell launcher, dry"), list(liquids.values()))   # no erd_point
    erd = ErdSettings(point=(0.0, 0.0, 0.0), components=(1, 2, 3, 4, 5, 6),
                      cset=[(AFT_SKIRT[1], c) for c in (1, 2, 3, 6)] + [(TOP_GRID, 1), (TOP_GRID, 2)])

    masses = {"core beams": float(m_beam.sum()), "payload": payload.mass,
              **{f"booster {s}x": float(bl.masses.sum()) for s in "+-"},
              **{f"{k} tank structure": tank_struct[k][0] for k in meshes},
              **{k: float(lq.liquid_mass) for k, lq in liquids.items()}}
    moment = (m_beam @ z_all + payload.mass * payload.cg[2] + N_BOOSTERS * (bl.masses @ bl.z)
              + sum(tank_struct[k][0] * tank_struct[k][1][2] + liquids[k].liquid_mass * liquids[k].cg[2]
                    for k in meshes))
    cg = np.array([0.0, 0.0, moment / sum(masses.values())])
    thrust = {"core": (CORE_THRUST, 0.0), **{f"booster {s}x": (bl.thrust, 0.0) for s in "+-"}}
    info = {"booster_thrust": bl.thrust, "booster_net_force": bl.on_core, "vehicle_parts": vehicle_parts,
            "beam_parts": beam_parts + booster_list + ring_arms, "tank_parts": by_tank, "tank_top_forces":
            {k: p.info["top_force"] for k, p in prestress.items()}}
    return ShellLauncher(merged.to_model(), merged, dry, erd, payload, meshes, prestress, liquids, axial, a, thrust,
                         masses, cg, tuple(tops), info)


__all__ = ["ShellLauncher", "shell_launcher", "spider", "LH2_TANK", "LOX_TANK", "WALL", "BULKHEAD", "SHELL_PAYLOAD",
           "DAMPING_TABLE"]
