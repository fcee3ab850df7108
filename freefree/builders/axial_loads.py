"""Axial forces of free sticks in flight: the equilibrated axial force distribution of a stick under thrust and
its inertia, and a strap-on booster's load path into the core (the launcher builders' dead-load prestress).

Axial force distribution (:func:`axial_force_distribution`)
-----------------------------------------------------------
A free flying stick along z with node masses m_j at heights z_j, an engine thrust T at the engine station
z_T and further external axial forces F_k (upward positive) at nodes z_k accelerates at

    a = (T + sum_k F_k) / sum_j m_j            (thrust over mass; Earth gravity is part of the apparent field)

The inertia loads -m_j a (dead loads: they keep their inertial direction) equilibrate the thrust exactly.
Cutting the stick at a section z and balancing the part above it gives the axial force (compression > 0)

    N(z) = a * (mass above z) - (thrust and forces F_k applied below z)

so N = 0 above the free top and below the free bottom, N jumps by m_j a across a node mass, and just above an
engine station with no mass on it N equals the thrust (a nozzle below the engine station hangs in tension).
N is piecewise constant between nodes. Masses may be given per node, or per element (each element's mass is
split half to each of its nodes; N_e is then the element-average of the exact linear N(z) of a uniform
element, and sum_e N_e l_e = int N dz exactly). For a stick in dead loads the ERD rigid-rotation term of the
beam K^g is alpha = -int N dz (docs/method.md section 6) and

    int N dz = a sum_j m_j z_j - T z_T - sum_k F_k z_k = m a (z_cg - z_thrust)   (no F_k)

i.e. alpha = -m a h, h the c.g. height above the thrust station, whatever the ERD point.

Boosters: load path (:func:`booster_axial_forces`)
--------------------------------------------------
Each strap-on booster is a parallel stick with its own thrust T_b at its thrust station. Its net axial force
P = T_b - m_b a (thrust minus its own inertia) enters the core at the attachment stations: a fraction
``forward_fraction`` (default 1, the Ariane 5 arrangement: the forward attachment carries the thrust, the aft
one only lateral loads) at the forward station, the rest at the aft station. In the booster the core's
reaction -P acts at those stations, so N_b = T_b - (mass below z) a between the thrust station and the forward
attachment (compression) and N_b = (mass above z) a above it; in the core the point forces +P (per booster)
enter at the attachment nodes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError


@dataclass
class AxialForces:
    """Equilibrated axial force of a stick: ``compression[e]`` (N > 0 in compression) in element e (nodes e,
    e+1), node masses, acceleration a, the external axial forces (upward, at nodes) and the inertia loads."""

    z_nodes: np.ndarray
    node_masses: np.ndarray
    acceleration: float
    external_forces: np.ndarray        # per node, upward positive (thrust, connection forces)
    compression: np.ndarray            # per element

    @property
    def inertia_loads(self) -> np.ndarray:
        """-m_j a per node (downward, along the apparent gravity)."""
        return -self.node_masses * self.acceleration

    @property
    def total_mass(self) -> float:
        return float(self.node_masses.sum())

    def at(self, z: float) -> float:
        """N at a section z (between nodes: that element's value; at a node: just above it; outside the stick:
        the free ends, zero up to round-off)."""
        above = self.z_nodes > z
        return float(self.acceleration * self.node_masses[above].sum() - self.external_forces[above].sum())

    def integral(self) -> float:
        """int N dz = sum_e N_e l_e."""
        return float(np.sum(self.compression * np.abs(np.diff(self.z_nodes))))

    def residual(self) -> float:
        """Net external force: sum of external forces plus inertia loads (zero when equilibrated)."""
        return float(self.external_forces.sum() + self.inertia_loads.sum())


def _node_masses(z: np.ndarray, masses) -> np.ndarray:
    m = np.asarray(masses, dtype=float).reshape(-1)
    n = z.size
    if m.size == n:
        out = m.copy()
    elif m.size == n - 1:
        out = np.zeros(n)
        out[:-1] += 0.5 * m
        out[1:] += 0.5 * m
    else:
        raise InputError(f"axial_force_distribution: masses must have one value per node ({n}) or per "
                         f"element ({n - 1}), got {m.size}")
    if not np.all(np.isfinite(out)) or np.any(out < 0):
        raise InputError("axial_force_distribution: masses must be finite and >= 0")
    return out


def _node_at(z: np.ndarray, zk: float, what: str) -> int:
    i = int(np.argmin(np.abs(z - zk)))
    if abs(z[i] - zk) > 1e-9 * max(1.0, float(np.max(np.abs(z)))):
        raise InputError(f"axial_force_distribution: {what} z = {zk} is not a node of the stick "
                         f"(nodes from {float(z.min())} to {float(z.max())}); forces enter at nodes")
    return i


def axial_force_distribution(z_nodes: Sequence[float], masses, thrust: float, thrust_z: float, *,
                             point_forces: Sequence[tuple[float, float]] = (),
                             acceleration: float | None = None, rtol: float = 1e-9) -> AxialForces:
    """Equilibrated axial force N (compression > 0) of a free stick under thrust (module docstring).

    ``z_nodes`` strictly increasing; ``masses`` per node or per element; ``thrust`` (N, upward) at the node
    ``thrust_z``; ``point_forces`` further (z, F) upward forces at nodes (booster connection forces). The
    acceleration is (thrust + sum F) / total mass; if ``acceleration`` is given the loads must equilibrate it
    (relative ``rtol``), else :class:`InputError`.
    """
    z = np.asarray(z_nodes, dtype=float).reshape(-1)
    if z.size < 2 or not np.all(np.isfinite(z)) or np.any(np.diff(z) <= 0):
        raise InputError("axial_force_distribution: z_nodes must be at least 2 finite, strictly increasing "
                         "heights")
    m = _node_masses(z, masses)
    total = float(m.sum())
    if total <= 0:
        raise InputError("axial_force_distribution: the stick has no mass")
    ext = np.zeros(z.size)
    ext[_node_at(z, float(thrust_z), "thrust station")] += float(thrust)
    for k, (zk, fk) in enumerate(point_forces):
        ext[_node_at(z, float(zk), f"point_forces[{k}]")] += float(fk)
    a_eq = float(ext.sum()) / total
    if acceleration is None:
        a = a_eq
    else:
        a = float(acceleration)
        scale = max(abs(float(thrust)), float(np.abs(ext).sum()), abs(a) * total, np.finfo(float).tiny)
        if abs(a * total - ext.sum()) > rtol * scale:
            raise InputError(f"axial_force_distribution: the loads are not equilibrated: external forces "
                             f"{ext.sum():.6g} N but mass x acceleration {a * total:.6g} N")
    above = a * (total - np.cumsum(m))                 # a * (mass above node e), e = 0..n-1
    f_above = ext.sum() - np.cumsum(ext)               # external forces at the nodes above node e
    N = above[:-1] - f_above[:-1]
    return AxialForces(z, m, a, ext, N)


def booster_axial_forces(z_nodes: Sequence[float], masses, thrust: float, thrust_z: float,
                         attach_z: tuple[float, float], acceleration: float, *,
                         forward_fraction: float = 1.0) -> tuple[AxialForces, dict]:
    """A strap-on booster's axial forces for the vehicle acceleration a, and the upward forces it puts into
    the core at its attachment stations ``attach_z`` = (aft, forward): P = T_b - m_b a, ``forward_fraction``
    of it at the forward station, the rest at the aft one (module docstring, load path). Returns
    (AxialForces of the booster, {z: force on the core})."""
    z = np.asarray(z_nodes, dtype=float).reshape(-1)
    m = _node_masses(z, masses)
    f = float(forward_fraction)
    if not 0.0 <= f <= 1.0:
        raise InputError(f"booster_axial_forces: forward_fraction must be in [0, 1], got {forward_fraction}")
    a = float(acceleration)
    P = float(thrust) - float(m.sum()) * a
    z_aft, z_fwd = (float(v) for v in attach_z)
    on_core = {z_fwd: f * P, z_aft: (1.0 - f) * P} if z_aft != z_fwd else {z_fwd: P}
    forces = [(zk, -pk) for zk, pk in on_core.items()]
    dist = axial_force_distribution(z, m, thrust, thrust_z, point_forces=forces, acceleration=a)
    return dist, on_core


__all__ = ["AxialForces", "axial_force_distribution", "booster_axial_forces"]
