"""A generic launcher stick model in flight: axial force distribution, dead-load prestress, liquids,
strap-on boosters, upper composite and a Craig-Bampton payload on an interface ring.

The stick's axial forces are :mod:`freefree.builders.axial_loads` (:func:`axial_force_distribution`,
:func:`booster_axial_forces`). The connections in :func:`generic_launcher` follow the boosters' load path: the aft
connection is stiff laterally only (x, y), the forward one in x, y, z and torsion (rz).

The connections are rigid arms from the core axis to the booster axis (:func:`stiff_connection`); the vertical
shear P they carry has no geometric stiffness here. Under a rigid rotation theta that leaves self-equilibrated
residual forces theta P at the connection nodes (theta 2P on the core, -theta P on each booster; zero net force
and moment), a small inconsistency of the stick idealisation. It does not change X'K^gX (the arms have no K^g)
nor the controlled rigid-body modes.

Liquids and the liquid's weight (coordination with :mod:`freefree.fluids`)
--------------------------------------------------------------------------
The LOX and LH2 tanks are :func:`freefree.fluids.beam_tank_liquid` (coupling (2)) on the core's axis beam,
gravity ``g`` = a (the apparent field of the flight event). The liquid's weight enters the beam at the tank
bottom: in the axial force distribution each liquid's mass is a load-only node mass at its tank-bottom node
(not a beam mass: the liquid's inertia is in the potential-flow mass matrix). The liquid's own gravity
stiffness then holds -m_liq a (z_cg,liq - z_bottom); the beam K^g carries the rest of its lever arm from the
tank bottom down. So the liquids are merged WITHOUT ``erd_point`` (fluids' docstring: with it the lever arm
ERD point..tank bottom would be counted twice), and

    K_rr(theta_x) = K_rr(theta_y) = -sum_beams int N dz - sum_liquids m_liq a (z_cg,liq - z_bottom)
                  = sum_i T_i z_Ti - m_total a z_cg          (the exact dead-load pendulum term)

In the case "K" (no prestress) only the liquids' term is left (their weight acting at the tank bottoms).

Payload (:func:`payload_cb`)
----------------------------
Four vertical adapter legs stand on the 4 interface-ring grids (radius ``RING_RADIUS``), a stiff arm cross at
their tops carries a central payload stick with two lumped equipment masses. Its dead-load K^g (legs: a
quarter of the payload above them each; stick: the mass above) is reduced with the same CB transformation
(``extra_matrices``). The CB boundary is the ring's 4 x 6 DOF. On the launcher side the ring grids are held by
stiff arms from the top node of the upper composite.

Inputs (SI; the module constants, documented here since others copy them)
--------------------------------------------------------------------------
Flight event: thrust / mass = 4.5 g0, g0 = 9.81 m/s^2 -> a = 44.145 m/s^2 (boosters near end of burn).

| part | item | value |
|---|---|---|
| core stage (axis, grids 1..31) | z = 0..30 m, 30 elements of 1 m | diameter 5.4 m (R = 2.7 m) |
| | aluminium skin, smeared stiffeners | E = 7.0e10 Pa, G = 2.7e10 Pa, t_eq = 6 mm |
| | A = 2 pi R t, I = pi R^3 t, J = 2 I | 0.1018 m^2, 0.3710 m^4, 0.7420 m^4 |
| | dry mass per length | 400 kg/m (12.0 t) |
| | engine at the thrust frame z = 0 (grid 1) | 2500 kg, I = (2500, 2500, 1000) kg m^2 |
| | core engine thrust T_c | 1.35 MN |
| LH2 tank | bottom z = 2 m, height 18 m, radius 2.6 m | fill 9.0 m, rho = 71 kg/m^3 -> 13.57 t |
| LOX tank | bottom z = 21 m, height 6 m, radius 2.6 m | fill 3.0 m, rho = 1141 kg/m^3 -> 72.69 t |
| upper composite (axis, grids 31..37) | z = 30..36 m, 6 elements | R = 2.7 m, t_eq = 4 mm, E = 7.0e10 Pa |
| | structure mass per length | 250 kg/m (1.5 t) |
| | upper stage (propellant, engine) at z = 32 m | 15000 kg, I = (4.7e4, 4.7e4, 5.5e4) kg m^2 |
| | equipment bay at z = 35 m | 1500 kg, I = (2.8e3, 2.8e3, 5.5e3) kg m^2 |
| boosters (2, grids 101..121, 201..221) | axes at x = +-4.6 m, z = 0..30 m, 20 elements | R = 1.525 m |
| | steel case | E = 2.1e11 Pa, G = 8.1e10 Pa, t_eq = 8 mm |
| | A, I, J | 0.07665 m^2, 0.08913 m^4, 0.1783 m^4 |
| | case + remaining propellant per length | 1200 kg/m (36 t) |
| | nozzle at the thrust station z = 0 | 6000 kg, I = (6000, 6000, 3000) kg m^2 |
| | nose at z = 30 m | 1000 kg |
| | thrust T_b | from the 4.5 g condition: (m_total a - T_c) / 2 |
| | attachments | aft z = 3 m: x, y; forward z = 21 m: x, y, z, rz |
| connections | stiff arms | k = 1e10 N/m, k_rot = 1e11 N m/rad per component |
| interface ring (grids 301, 311, 321, 331) | z = 36 m, radius 1.3 m, 4 grids | held by stiff arms from grid 37 |
| payload (CB) | 4 legs z = 36..36.8 m (CFRP tube) | E = 7.0e10, A = 2.0e-3 m^2, I = 1.0e-5 m^4, 10 kg/m |
| | central stick z = 36.8..40.8 m (grids 501..505) | E = 7.0e10, R = 0.6 m, t = 4 mm, 150 kg/m |
| | lumped: propulsion module z = 37.8 m | 2000 kg, I = (800, 800, 900) kg m^2 |
| | lumped: platform z = 39.8 m | 2400 kg, I = (1500, 1500, 1200) kg m^2 |
| | total | 5032 kg, c.g. about 2.86 m above the interface |
| | CB | fixed-interface modes below 300 Hz (12; first 9.68 Hz lateral), 1 % modal damping |
| totals | axis 32.5 t, boosters 2 x 43 t, LH2 13.57 t, LOX 72.69 t, payload 5.03 t | 209.8 t, c.g. z = 18.21 m |
| | booster thrust T_b, net force into the core P | 3.956 MN, 2.058 MN each |

Tank pressure (follower prestress, case "follower" + "follower_correction"): ullage pressures 2.0 bar (LH2) and
3.0 bar (LOX) push the domes apart, a tension N_p = p pi R_tank^2 (4.25 and 6.37 MN) in the core elements
along each tank, with the dome forces following the rotation of the tank ends: K^g_follower of those elements
and K^cor (beam3d's follower correction; along a tank it telescopes to the two dome nodes). The pair is
self-equilibrated and follows the structure, so it adds no rigid-body residual: (K^g_follower + K^cor) X = 0,
no pendulum term, and the system is nonsymmetric (a dense general eigen solve, the direct FRF).

Liquid of the upper stage is a lumped mass (no sloshing). ERD point: the core engine node (0, 0, 0). c-set
(global sensing, statically determinate): grid 1 components 1, 2, 3, 6 and grid 37 components 1, 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from ..analysis import ErdSettings, Model
from ..assembly import Assembly, Substructure, assemble
from ..cb import CBModel, craig_bampton
from ..dofsets import DofTable
from ..formats.drawing import Drawing
from ..fluids import MergedModel, beam_tank_liquid, merge
from .axial_loads import AxialForces, _node_at, _node_masses, axial_force_distribution, booster_axial_forces
from .beam3d import beam3d
from .common import StructuralModel
from ..substructures import ReduceSettings, SubstructureInput, interface_force_otm

G0 = 9.81
G_LOAD = 4.5

# core stage and upper composite (one axis beam, per-element properties)
CORE_LENGTH, CORE_ELEMENTS = 30.0, 30
UPPER_LENGTH, UPPER_ELEMENTS = 6.0, 6
R_CORE = 2.7
E_AL, G_AL = 7.0e10, 2.7e10
T_CORE, T_UPPER = 0.006, 0.004
MU_CORE, MU_UPPER = 400.0, 250.0
CORE_ENGINE = (2500.0, 2500.0, 2500.0, 1000.0)          # (mass, Ixx, Iyy, Izz) at z = 0
CORE_THRUST = 1.35e6
UPPER_STAGE = (32.0, (15000.0, 4.7e4, 4.7e4, 5.5e4))
EQUIPMENT_BAY = (35.0, (1500.0, 2.8e3, 2.8e3, 5.5e3))

# tanks (radius 2.6 m inside the 2.7 m skin)
R_TANK = 2.6
LH2 = {"z_bottom": 2.0, "height": 18.0, "fill": 9.0, "rho": 71.0, "pressure": 2.0e5}
LOX = {"z_bottom": 21.0, "height": 6.0, "fill": 3.0, "rho": 1141.0, "pressure": 3.0e5}

# boosters
N_BOOSTERS = 2
BOOSTER_X = 4.6
BOOSTER_LENGTH, BOOSTER_ELEMENTS = 30.0, 20
R_BOOSTER = 1.525
E_ST, G_ST = 2.1e11, 8.1e10
T_BOOSTER = 0.008
MU_BOOSTER = 1200.0
BOOSTER_NOZZLE = (6000.0, 6000.0, 6000.0, 3000.0)
BOOSTER_NOSE = (1000.0, 0.0, 0.0, 0.0)
ATTACH_AFT, ATTACH_FWD = 3.0, 21.0
K_CONNECTION, K_ROT_CONNECTION = 1.0e10, 1.0e11

# interface ring and payload
RING_RADIUS = 1.3
LEG_HEIGHT = 0.8
LEG = {"E": 7.0e10, "G": 2.7e10, "A": 2.0e-3, "I": 1.0e-5, "mu": 10.0}
PAYLOAD_LENGTH, PAYLOAD_ELEMENTS = 4.0, 4
R_PAYLOAD, T_PAYLOAD, MU_PAYLOAD = 0.6, 0.004, 150.0
# lumped payload masses (mass, Ixx, Iyy, Izz), keyed by the height above the stick bottom
PAYLOAD_MASSES = {1.0: (2000.0, 800.0, 800.0, 900.0), 3.0: (2400.0, 1500.0, 1500.0, 1200.0)}
PAYLOAD_CUTOFF_HZ = 300.0
PAYLOAD_DAMPING = 0.01

# grid numbering
AXIS_FIRST = 1
BOOSTER_FIRST = (101, 201)
RING_GRIDS = (301, 311, 321, 331)
PAYLOAD_FIRST = 501
LH2_FIRST, LOX_FIRST = 6001, 7001


def tube(radius: float, t: float) -> dict:
    """Thin circular tube: A = 2 pi R t, I = pi R^3 t (both axes), J = 2 I."""
    A = 2.0 * np.pi * radius * t
    I = np.pi * radius ** 3 * t
    return {"A": A, "Iy": I, "Iz": I, "J": 2.0 * I}


# ---- stiff connections ----------------------------------------------------------------------------------
def stiff_connection(grid_a: int, xyz_a, grid_b: int, xyz_b, components: Sequence[int] = (1, 2, 3, 4, 5, 6),
                     k: float = K_CONNECTION, k_rot: float = K_ROT_CONNECTION) -> StructuralModel:
    """A stiff arm from grid a to grid b: springs on the relative motion of b with respect to the rigid
    extension of a, du = u_b - (u_a + theta_a x (p_b - p_a)), dtheta = theta_b - theta_a, for the listed
    components (1-3: k, 4-6: k_rot). K = sum_j k_j B_j' B_j; rigid motion gives B X = 0 exactly. No mass."""
    pa, pb = np.asarray(xyz_a, float), np.asarray(xyz_b, float)
    r = pb - pa
    skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    # du = u_b - u_a + r x theta_a  (theta x r = -r x theta = -skew(r) theta)
    B = np.zeros((6, 12))
    B[:3, 6:9] = np.eye(3)
    B[:3, 0:3] = -np.eye(3)
    B[:3, 3:6] = skew
    B[3:, 9:12] = np.eye(3)
    B[3:, 3:6] = -np.eye(3)
    K = np.zeros((12, 12))
    for c in components:
        kc = k if c <= 3 else k_rot
        K += kc * np.outer(B[c - 1], B[c - 1])
    dofs = DofTable([grid_a] * 6 + [grid_b] * 6, list(range(1, 7)) * 2, [pa] * 6 + [pb] * 6)
    return StructuralModel(dofs, sp.csr_matrix((12, 12)), sp.csr_matrix(K), {"dead": sp.csr_matrix((12, 12))},
                           description=f"stiff connection {grid_a}-{grid_b} components {list(components)}")


def _sub(name: str, model: StructuralModel, pressure: StructuralModel | None = None) -> Substructure:
    """A beam part with its dead-load K^g and, with ``pressure`` (the same beam under the tank-pressure
    tension), the follower K^g and K^cor."""
    extra = {"dead": model.geometric_stiffness["dead"]}
    if pressure is not None:
        extra.update(follower=pressure.geometric_stiffness["follower"],
                     follower_correction=pressure.follower_correction)
    return Substructure(name=name, K=model.stiffness, M=model.mass, dofs=model.dofs, extra=extra)


def chain_drawing(parts: Iterable[Substructure]) -> Drawing:
    """Lines between consecutive grids of each 1D part (a beam's nodes are numbered along it; a stiff arm
    has two grids)."""
    rows = []
    for part in parts:
        grids = list(dict.fromkeys(int(g) for g in part.dofs.grid))
        rows += list(zip(grids[:-1], grids[1:]))
    return Drawing.of(rows)


def tank_pressure_compression(z_nodes: np.ndarray, tanks: Sequence[Mapping]) -> np.ndarray:
    """Per element of a stick along z: the axial force (compression > 0) of the ullage pressure, -p pi R^2 on
    the elements between each tank's bottom and top, 0 elsewhere."""
    zc = 0.5 * (z_nodes[:-1] + z_nodes[1:])
    out = np.zeros(zc.size)
    for t in tanks:
        inside = (zc > t["z_bottom"]) & (zc < t["z_bottom"] + t["height"])
        out[inside] -= t["pressure"] * np.pi * R_TANK ** 2
    return out


def _with_follower(model: Assembly, description: str) -> StructuralModel:
    """A StructuralModel of an assembly's matrices with its dead and follower K^g and K^cor."""
    return StructuralModel(model.dofs, model.M, model.K, {"dead": model.extra["dead"],
                                                          "follower": model.extra["follower"]},
                           follower_correction=model.extra["follower_correction"], description=description)


def _lumped_node_masses(z: np.ndarray, mu: np.ndarray, lumped: Mapping[float, tuple]) -> np.ndarray:
    m = _node_masses(z, mu * np.diff(z))
    for zk, vals in lumped.items():
        m[_node_at(z, zk, "lumped mass")] += vals[0]
    return m


def _lumped_grids(z: np.ndarray, first: int, lumped: Mapping[float, tuple]) -> dict:
    return {first + _node_at(z, zk, "lumped mass"): vals for zk, vals in lumped.items()}


# ---- boosters ----------------------------------------------------------------------------------------
@dataclass
class BoosterLoadPath:
    """The boosters' stick (``z``, node ``masses``), their thrust T_b = (m_total a - T_c) / n_b, their axial
    forces, the forces ``on_core`` (z -> upward force per booster) and the core's axial forces ``core``."""

    z: np.ndarray
    masses: np.ndarray
    lumped: dict
    thrust: float
    forces: AxialForces
    on_core: dict
    core: AxialForces
    attach: tuple


def booster_load_path(z_core: np.ndarray, load_core: np.ndarray, acceleration: float, *,
                      elements: int = BOOSTER_ELEMENTS, attach: tuple[float, float] = (ATTACH_AFT, ATTACH_FWD)
                      ) -> BoosterLoadPath:
    """The boosters' thrust from the g-load condition, a (sum m_core + n_b m_b) = T_c + n_b T_b, and the
    equilibrated axial forces of the boosters and of the core stick (node masses ``load_core`` at
    ``z_core``, load-only masses included), the boosters' net force entering the core at ``attach``
    (module docstring, load path)."""
    z_b = np.linspace(0.0, BOOSTER_LENGTH, elements + 1)
    lumped = {0.0: BOOSTER_NOZZLE, BOOSTER_LENGTH: BOOSTER_NOSE}
    m_b = _lumped_node_masses(z_b, np.full(elements, MU_BOOSTER), lumped)
    m_total = float(np.sum(load_core) + N_BOOSTERS * m_b.sum())
    T_b = (m_total * acceleration - CORE_THRUST) / N_BOOSTERS
    booster_f, on_core = booster_axial_forces(z_b, m_b, T_b, 0.0, attach, acceleration)
    core = axial_force_distribution(z_core, load_core, CORE_THRUST, 0.0,
                                    point_forces=[(zk, N_BOOSTERS * pk) for zk, pk in on_core.items()],
                                    acceleration=acceleration)
    return BoosterLoadPath(z_b, m_b, lumped, T_b, booster_f, on_core, core, tuple(attach))


def booster_parts(path: BoosterLoadPath, core_grids: Mapping[float, int]) -> tuple[list[Substructure], list[str]]:
    """The boosters' beams (dead-load K^g of ``path.forces``) and their connections to the core grids
    ``core_grids`` (attachment z -> grid on the axis): aft x, y; forward x, y, z, rz. Returns the parts (per
    booster: beam, aft, forward) and the boosters' names."""
    z_b = path.z
    bprops = tube(R_BOOSTER, T_BOOSTER)
    z_aft, z_fwd = path.attach
    parts, names = [], []
    for first, side in zip(BOOSTER_FIRST, (1.0, -1.0)):
        x = side * BOOSTER_X
        nodes = np.column_stack([np.full_like(z_b, x), np.zeros_like(z_b), z_b])
        booster = beam3d(nodes=nodes, E=E_ST, G=G_ST, mass_per_length=MU_BOOSTER, compression=path.forces.compression,
                         first_grid=first, lumped_masses=_lumped_grids(z_b, first, path.lumped), **bprops)
        name = f"booster {'+' if side > 0 else '-'}x"
        names.append(name)
        parts.append(_sub(name, booster))
        for zk, comps, tag in ((z_aft, (1, 2), "aft"), (z_fwd, (1, 2, 3, 6), "fwd")):
            b = first + _node_at(z_b, zk, f"{tag} attachment")
            parts.append(_sub(f"{name} {tag}", stiff_connection(core_grids[zk], (0, 0, zk), b, (x, 0, zk), comps)))
    return parts, names


# ---- payload ------------------------------------------------------------------------------------------
@dataclass
class Payload:
    cb: CBModel
    full: Assembly
    mass: float
    cg: np.ndarray
    stick_forces: AxialForces
    leg_compression: float
    ring_xyz: dict
    reduce: ReduceSettings | None = None     # the Craig-Bampton settings that made ``cb`` from ``full``


@dataclass(frozen=True)
class PayloadDesign:
    """The payload frame's inputs (module docstring; the defaults are the module constants): the four legs
    (``leg``: E, G, A, I, mu) of height ``leg_height``, the central stick (``length`` in ``elements``, tube
    ``radius`` x ``t``, ``mu`` per length) and its lumped masses (height above the stick bottom: (mass, Ixx,
    Iyy, Izz); at stick nodes)."""

    leg: Mapping = field(default_factory=lambda: dict(LEG))
    leg_height: float = LEG_HEIGHT
    length: float = PAYLOAD_LENGTH
    elements: int = PAYLOAD_ELEMENTS
    radius: float = R_PAYLOAD
    t: float = T_PAYLOAD
    mu: float = MU_PAYLOAD
    masses: Mapping = field(default_factory=lambda: dict(PAYLOAD_MASSES))


def payload_cb(acceleration: float, z_interface: float = CORE_LENGTH + UPPER_LENGTH, *,
               cutoff_hz: float = PAYLOAD_CUTOFF_HZ, damping: float = PAYLOAD_DAMPING,
               design: PayloadDesign | None = None) -> Payload:
    """The payload frame (module docstring, or ``design``) with its dead-load K^g, reduced by Craig-Bampton on
    the ring."""
    d = design or PayloadDesign()
    LEG, LEG_HEIGHT = d.leg, d.leg_height                          # noqa: N806 (the module's names)
    zt = z_interface + LEG_HEIGHT
    ring = {g: np.array([RING_RADIUS * np.cos(t), RING_RADIUS * np.sin(t), z_interface])
            for g, t in zip(RING_GRIDS, np.arange(4) * np.pi / 2)}
    zs = zt + np.linspace(0.0, d.length, d.elements + 1)
    lumped = {zt + h: v for h, v in d.masses.items()}
    m_stick = _lumped_node_masses(zs, np.full(d.elements, d.mu), lumped)
    stick_f = axial_force_distribution(zs, m_stick, m_stick.sum() * acceleration, zs[0])
    leg_mass = LEG["mu"] * LEG_HEIGHT
    n_leg = acceleration * (m_stick.sum() / 4.0 + 0.5 * leg_mass)     # mass above the leg's element
    subs = []
    stick = beam3d(nodes=np.column_stack([np.zeros_like(zs), np.zeros_like(zs), zs]), E=LEG["E"], G=G_AL,
                   mass_per_length=d.mu, compression=stick_f.compression, first_grid=PAYLOAD_FIRST,
                   lumped_masses=_lumped_grids(zs, PAYLOAD_FIRST, lumped), **tube(d.radius, d.t))
    subs.append(_sub("payload stick", stick))
    for g, p in ring.items():
        top = p + np.array([0.0, 0.0, LEG_HEIGHT])
        leg = beam3d(nodes=np.vstack([p, top]), E=LEG["E"], G=LEG["G"], A=LEG["A"], Iy=LEG["I"], Iz=LEG["I"],
                     J=2 * LEG["I"], mass_per_length=LEG["mu"], compression=n_leg, orientation=(1, 1, 0),
                     first_grid=g)
        subs.append(_sub(f"leg {g}", leg))
        subs.append(_sub(f"arm {g}", stiff_connection(PAYLOAD_FIRST, (0, 0, zt), g + 1, top)))
    full = assemble(subs)
    boundary = [(g, c) for g in RING_GRIDS for c in range(1, 7)]
    cb = craig_bampton(full.K, full.M, full.dofs, boundary, cutoff_hz=cutoff_hz,
                       extra_matrices={"dead": full.extra["dead"]}, damping=damping,
                       reference_point=(0.0, 0.0, z_interface), name="payload")
    mass = float(m_stick.sum() + 4 * leg_mass)
    cg_z = float((m_stick @ zs + 4 * leg_mass * (z_interface + 0.5 * LEG_HEIGHT)) / mass)
    settings = ReduceSettings(boundary=boundary, cutoff_hz=cutoff_hz, damping=damping,
                              reference_point=(0.0, 0.0, z_interface))
    return Payload(cb, full, mass, np.array([0.0, 0.0, cg_z]), stick_f, n_leg, ring, settings)


# ---- the launcher ------------------------------------------------------------------------------------------
@dataclass
class Launcher:
    """What :func:`generic_launcher` builds. ``model`` is the analysis model (wet, prestress case "dead");
    ``dry`` the assembled structure (no liquids); ``erd`` the ERD settings (point, components, c-set)."""

    model: Model
    merged: MergedModel
    dry: Assembly
    erd: ErdSettings
    payload: Payload
    liquids: dict
    axial: dict                      # "axis", "booster +x", "booster -x" -> AxialForces
    acceleration: float
    thrust: dict                     # name -> (thrust N, station z)
    component_masses: dict           # name -> kg
    engine_grid: int
    ring_grids: tuple
    info: dict = field(default_factory=dict)

    @property
    def total_mass(self) -> float:
        return float(sum(self.component_masses.values()))

    def expected_alpha(self) -> dict:
        """Expected ERD K_rr of the lateral rotations (both equal) from the axial forces and the liquids:
        beams -sum int N dz (incl. the payload legs and stick), liquids -m a (z_cg - z_bottom), and the exact
        dead-load value sum T z_T - m a z_cg about any point."""
        beams = -sum(f.integral() for f in self.axial.values())
        beams -= self.payload.stick_forces.integral() + 4 * self.payload.leg_compression * LEG_HEIGHT
        liq = -sum(lq.liquid_mass * self.acceleration * (lq.cg[2] - lq.z_bottom) for lq in self.liquids.values())
        z_cg = self.info["cg"][2]
        exact = sum(T * z for T, z in self.thrust.values()) - self.total_mass * self.acceleration * z_cg
        return {"beams": beams, "liquids": liq, "total": beams + liq, "exact_dead_load": exact,
                "liquids_only": liq}

    def substructure_inputs(self) -> list[SubstructureInput]:
        """The launcher as a job's substructures (freefree.substructures): "vehicle", the wet launcher
        without the payload (every beam, connection and ring arm, with the liquids; full, fluid set given),
        and "payload", the payload's full model with the Craig-Bampton settings that made ``payload.cb``
        (the job reduces it). Assembled, they are ``model``."""
        v = merge(_with_follower(assemble(self.info["vehicle_parts"]), "generic launcher without payload, dry"),
                  list(self.liquids.values()))
        full = self.payload.full
        return [SubstructureInput("vehicle", v.dofs, v.stiffness, v.mass,
                                  {**v.geometric_stiffness, "follower_correction": v.follower_correction},
                                  fluid_set=list(v.fluid_set)),
                SubstructureInput("payload", full.dofs, full.K, full.M, {"dead": full.extra["dead"]},
                                  reduce=self.payload.reduce)]

    def drawings(self) -> dict[str, Drawing]:
        """The substructures' drawings ("vehicle", "payload"): every beam as the chain of its grids and every
        stiff arm as the line between its two (the liquids' free-surface grids are drawn as points)."""
        return {"vehicle": chain_drawing(self.info["vehicle_parts"]),
                "payload": chain_drawing(self.payload.full.substructures.values())}

    def interface_force_otm(self, prestress: Sequence[str] = ()) -> dict:
        """OTM rows (1 x N, on the absolute n-set of ``model``) of the payload interface lateral force: the
        resultant Fx of the 4 ring grids, F_b = [M_bb M_bq] xdd + [K_bb K_bq] x (CB rows, plus the reduced
        K^g rows when "dead" is in ``prestress``: the prestressed payload's boundary equilibrium).
        Returns {"acceleration": A, "displacement": D} (:func:`freefree.substructures.interface_force_otm`)."""
        return interface_force_otm(self.dry, "payload", self.model.dofs.size, 1, prestress=prestress)


def generic_launcher(*, g_load: float = G_LOAD, g0: float = G0, fluid_mesh: int = 3,
                     payload_cutoff_hz: float = PAYLOAD_CUTOFF_HZ) -> Launcher:
    """Build the generic launcher of the module docstring for thrust/mass = ``g_load`` g0."""
    a = float(g_load) * float(g0)
    # axis beam: core (z 0..30) + upper composite (30..36)
    z_axis = np.concatenate([np.linspace(0.0, CORE_LENGTH, CORE_ELEMENTS + 1),
                             CORE_LENGTH + np.linspace(0.0, UPPER_LENGTH, UPPER_ELEMENTS + 1)[1:]])
    n_el = z_axis.size - 1
    is_core = np.arange(n_el) < CORE_ELEMENTS
    mu_axis = np.where(is_core, MU_CORE, MU_UPPER)
    props = {k: np.where(is_core, tube(R_CORE, T_CORE)[k], tube(R_CORE, T_UPPER)[k]) for k in ("A", "Iy", "Iz", "J")}
    axis_lumped = {0.0: CORE_ENGINE, UPPER_STAGE[0]: UPPER_STAGE[1], EQUIPMENT_BAY[0]: EQUIPMENT_BAY[1]}
    axis_nodes = np.column_stack([np.zeros_like(z_axis), np.zeros_like(z_axis), z_axis])
    top_grid = AXIS_FIRST + z_axis.size - 1
    engine_grid = AXIS_FIRST

    # liquids on the core (built on the axis beam without prestress: only its DOF table is used)
    probe = beam3d(nodes=axis_nodes, E=E_AL, G=G_AL, mass_per_length=mu_axis, first_grid=AXIS_FIRST, **props)
    liquids = {}
    for name, spec, first in (("LH2", LH2, LH2_FIRST), ("LOX", LOX, LOX_FIRST)):
        liquids[name] = beam_tank_liquid("cylinder", (R_TANK, spec["height"]), spec["fill"], spec["rho"], a,
                                         probe.dofs, z_bottom=spec["z_bottom"], n=fluid_mesh, first_grid=first)

    payload = payload_cb(a, z_axis[-1], cutoff_hz=payload_cutoff_hz)

    # boosters: node masses, then thrust from the 4.5 g condition
    m_axis = _lumped_node_masses(z_axis, mu_axis, axis_lumped)
    load_axis = m_axis.copy()
    for lq in liquids.values():
        load_axis[_node_at(z_axis, lq.z_bottom, "tank bottom")] += lq.liquid_mass
    load_axis[-1] += payload.mass
    bl = booster_load_path(z_axis, load_axis, a)
    z_b, m_b, T_b, booster_f, on_core, axis_f = bl.z, bl.masses, bl.thrust, bl.forces, bl.on_core, bl.core

    subs = []
    axis = beam3d(nodes=axis_nodes, E=E_AL, G=G_AL, mass_per_length=mu_axis, compression=axis_f.compression,
                  first_grid=AXIS_FIRST, lumped_masses=_lumped_grids(z_axis, AXIS_FIRST, axis_lumped), **props)
    pressurised = beam3d(nodes=axis_nodes, E=E_AL, G=G_AL, mass_per_length=mu_axis, first_grid=AXIS_FIRST,
                         compression=tank_pressure_compression(z_axis, (LH2, LOX)), **props)
    subs.append(_sub("axis", axis, pressurised))
    axial = {"axis": axis_f}
    g_aft = AXIS_FIRST + _node_at(z_axis, ATTACH_AFT, "aft attachment")
    g_fwd = AXIS_FIRST + _node_at(z_axis, ATTACH_FWD, "forward attachment")
    parts, tops = booster_parts(bl, {ATTACH_AFT: g_aft, ATTACH_FWD: g_fwd})
    subs += parts
    axial.update({name: booster_f for name in tops})
    for g, p in payload.ring_xyz.items():
        subs.append(_sub(f"ring arm {g}", stiff_connection(top_grid, axis_nodes[-1], g, p)))
    vehicle_parts = list(subs)                    # everything but the payload: the "vehicle" substructure
    subs.append(Substructure(name="payload", cb=payload.cb))
    dry = assemble(subs)
    structure = _with_follower(dry, "generic launcher, dry")
    merged = merge(structure, list(liquids.values()))          # no erd_point: K^g carries the lever arm
    model = merged.to_model()
    erd = ErdSettings(point=(0.0, 0.0, 0.0), components=(1, 2, 3, 4, 5, 6),
                      cset=[(engine_grid, c) for c in (1, 2, 3, 6)] + [(top_grid, 1), (top_grid, 2)])

    masses = {"axis structure": float(m_axis.sum()), "payload": payload.mass,
              **{f"booster {s}x": float(m_b.sum()) for s in "+-"},
              **{name: float(lq.liquid_mass) for name, lq in liquids.items()}}
    z_cg = (m_axis @ z_axis + payload.mass * payload.cg[2] + N_BOOSTERS * (m_b @ z_b)
            + sum(lq.liquid_mass * lq.cg[2] for lq in liquids.values())) / sum(masses.values())
    thrust = {"core": (CORE_THRUST, 0.0), **{f"booster {s}x": (T_b, 0.0) for s in "+-"}}
    info = {"cg": [0.0, 0.0, float(z_cg)], "booster_thrust": T_b, "booster_net_force": on_core,
            "top_grid": top_grid, "attachment_grids": {"aft": g_aft, "fwd": g_fwd}, "vehicle_parts": vehicle_parts}
    return Launcher(model, merged, dry, erd, payload, liquids, axial, a, thrust, masses, engine_grid,
                    RING_GRIDS, info)


__all__ = ["AxialForces", "axial_force_distribution", "booster_axial_forces", "stiff_connection", "payload_cb",
           "Payload", "PayloadDesign", "Launcher", "BoosterLoadPath", "booster_load_path", "booster_parts",
           "generic_launcher", "tube"]
