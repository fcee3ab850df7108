"""3D Euler-Bernoulli frame (beam) along a polyline, 6 DOF per node (docs/method.md sections 2, 3 and 6).

Consecutive nodes are joined by two-node elements. DOF per node: components 1..6 of the basic frame
(translations x, y, z, rotations about x, y, z), so the DOF table fits docs/method.md section 2 directly.

Element frame. For an element from p1 to p2 of length l the local x axis is e1 = (p2 - p1) / l; the local
y axis e2 is the ``orientation`` vector v with its e1 part removed, normalised; e3 = e1 x e2. The
direction-cosine matrix is Lambda = [e1; e2; e3] (rows), local = Lambda basic, and the 12 x 12
transformation is T = diag(Lambda, Lambda, Lambda, Lambda). Local DOF order per node
(u, v, w, theta_x, theta_y, theta_z). Element matrices in the basic frame: T' k_local T.

Local element matrices (mu = mass per length, rho_J = rotary (polar) inertia per length, N = axial force,
N > 0 in compression as in docs/method.md section 6):

- axial (u1, u2):              K = EA / l [[1, -1], [-1, 1]],   M = mu l / 6 [[2, 1], [1, 2]]
- torsion (theta_x1, theta_x2): K = GJ / l [[1, -1], [-1, 1]],   M = rho_J l / 6 [[2, 1], [1, 2]]
- bending in x-y (v1, theta_z1, v2, theta_z2), theta_z = dv/dx, with EI = E Iz: the planar matrices of
  :mod:`freefree.builders.beam2d` (docs/method.md section 6),
      M   = mu l / 420 [[156, 22l, 54, -13l], [22l, 4l^2, 13l, -3l^2], [54, 13l, 156, -22l], [-13l, -3l^2, -22l, 4l^2]]
      K   = EI / l^3 [[12, 6l, -12, 6l], [6l, 4l^2, -6l, 2l^2], [-12, -6l, 12, -6l], [6l, 2l^2, -6l, 4l^2]]
      K^g = -N / (30 l) [[36, 3l, -36, 3l], [3l, 4l^2, -3l, -l^2], [-36, -3l, 36, -3l], [3l, -l^2, -3l, 4l^2]]
      K^cor = -N [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, -1], [0, 0, 0, 0]]
- bending in x-z (w1, theta_y1, w2, theta_y2), with EI = E Iy: here theta_y = -dw/dx, so the slope DOF is
  -theta_y; with S = diag(1, -1, 1, -1) every planar matrix X above becomes S X S (signs of the w-theta_y
  couplings flip; K^cor, nonsymmetric, transforms the same way since S' = S).

K^g has no axial or torsional terms. In each bending plane a rigid rotation theta about node 1 is the planar
motion {0, theta, theta l, theta}, for which K^g gives the residual forces {N theta, 0, -N theta, 0} and
K^g + K^cor gives zero, so (K^g + K^cor) X = 0 for every geometric rigid-body vector X (section 3).

Returned: ``geometric_stiffness = {"dead": KG, "follower": KG.copy()}`` and ``follower_correction = KC``
(nonsymmetric), all CSR in the order of ``dofs`` (grid first_grid + i for node i, components 1..6).

Example: a 10 m launcher stick along z, 20 elements, 5 kN compression, a 100 kg payload at the top

>>> import numpy as np
>>> nodes = np.column_stack([np.zeros(21), np.zeros(21), np.linspace(0.0, 10.0, 21)])
>>> m = beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.01, Iy=2e-4, Iz=2e-4, J=4e-4,
...            mass_per_length=30.0, compression=5000.0, lumped_masses={21: (100.0, 1.0, 1.0, 2.0)})
>>> m.mass.shape, len(m.dofs), int(m.dofs.grid[-1]), m.dofs.component[:6].tolist()
((126, 126), 126, 21, [1, 2, 3, 4, 5, 6])
>>> round(float(m.mass[0::6, 0::6].sum()), 6)     # rigid x translation: 30 kg/m * 10 m + 100 kg
400.0
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from .beam2d import (element_follower_correction, element_geometric_stiffness, element_mass,
                     element_stiffness)
from ..formats.drawing import Drawing
from .common import StructuralModel, assemble_chain

_PARALLEL_TOL = 1e-6          # |sin| between orientation and element axis below which they are "parallel"
_S = np.array([1.0, -1.0, 1.0, -1.0])          # slope dw/dx = -theta_y in the x-z plane
_AXIAL = np.array([0, 6])                      # local u1, u2
_TORSION = np.array([3, 9])                    # local theta_x1, theta_x2
_PLANE_XY = np.array([1, 5, 7, 11])            # local v1, theta_z1, v2, theta_z2
_PLANE_XZ = np.array([2, 4, 8, 10])            # local w1, theta_y1, w2, theta_y2
_DEFAULT_ORIENTATIONS = [np.array(v, dtype=float) / np.linalg.norm(v) for v in (
    (0, 1, 0), (0, 0, 1), (1, 0, 0), (1, 1, 1), (1, -1, 1), (1, 1, -1), (-1, 1, 1))]


# ---- input checks ------------------------------------------------------------------------------
def _check_nodes(nodes) -> np.ndarray:
    try:
        xyz = np.asarray(nodes, dtype=float)
    except (TypeError, ValueError):
        raise InputError("beam3d: nodes must be an array of numbers of shape (n_nodes, 3)") from None
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise InputError(f"beam3d: nodes must be an array of shape (n_nodes, 3), got shape {xyz.shape}")
    if xyz.shape[0] < 2:
        raise InputError(f"beam3d: nodes must hold at least 2 nodes, got {xyz.shape[0]}")
    if not np.all(np.isfinite(xyz)):
        i = int(np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))[0])
        raise InputError(f"beam3d: nodes row {i} has non-finite coordinates {xyz[i].tolist()}")
    return xyz


def _check_first_grid(first_grid) -> int:
    try:
        ok = int(first_grid) == first_grid and not isinstance(first_grid, bool)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"beam3d: first_grid must be an integer, got {first_grid!r}")
    return int(first_grid)


def _element_lengths(xyz: np.ndarray, first_grid: int) -> np.ndarray:
    d = np.diff(xyz, axis=0)
    lengths = np.linalg.norm(d, axis=1)
    scale = max(float(np.max(np.abs(xyz))), 1.0)
    bad = np.flatnonzero(lengths <= 1e-12 * scale)
    if bad.size:
        e = int(bad[0])
        raise InputError(f"beam3d: nodes: element {e} (grids {first_grid + e} and {first_grid + e + 1}) "
                         "has zero length")
    return lengths


def _per_element(name: str, value, n_elements: int, positive: bool = True) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n_elements):
        raise InputError(f"beam3d: {name} must be one number or one per element ({n_elements}), "
                         f"got shape {arr.shape}")
    arr = np.broadcast_to(arr, (n_elements,)).astype(float)
    if not np.all(np.isfinite(arr)):
        e = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f"beam3d: {name} must be finite, got {arr[e]} for element {e}")
    if positive and np.any(arr <= 0):
        e = int(np.flatnonzero(arr <= 0)[0])
        raise InputError(f"beam3d: {name} must be positive, got {arr[e]} for element {e}")
    return arr


def _min_sine(v: np.ndarray, axes: np.ndarray) -> tuple[float, int]:
    s = np.linalg.norm(np.cross(axes, v), axis=1)
    return float(np.min(s)), int(np.argmin(s))


def _orientation(orientation, axes: np.ndarray) -> np.ndarray:
    """Unit orientation vector; the default is the first candidate at >= 30 degrees to every element."""
    if orientation is None:
        scores = [_min_sine(v, axes)[0] for v in _DEFAULT_ORIENTATIONS]
        good = [i for i, s in enumerate(scores) if s >= 0.5]
        return _DEFAULT_ORIENTATIONS[good[0] if good else int(np.argmax(scores))]
    v = np.asarray(orientation, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) == 0:
        raise InputError("beam3d: orientation must be a finite nonzero 3-vector, "
                         f"got {np.asarray(orientation).tolist()}")
    v = v / np.linalg.norm(v)
    s, e = _min_sine(v, axes)
    if s < _PARALLEL_TOL:
        raise InputError(f"beam3d: orientation {v.tolist()} is parallel to element {e} "
                         f"(axis {axes[e].tolist()}); give a vector off every element axis")
    return v


# ---- element matrices --------------------------------------------------------------------------
def direction_cosines(axis: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """Lambda = [e1; e2; e3] (rows) for unit element axis e1 and orientation vector (local = Lambda basic)."""
    e1 = axis / np.linalg.norm(axis)
    e2 = orientation - np.dot(orientation, e1) * e1
    e2 = e2 / np.linalg.norm(e2)
    return np.vstack([e1, e2, np.cross(e1, e2)])


def _rod(k: float) -> np.ndarray:
    return k * np.array([[1.0, -1.0], [-1.0, 1.0]])


def _rod_mass(m: float) -> np.ndarray:
    return m / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])


def _place(k_xy: np.ndarray | None, k_xz: np.ndarray | None, k_ax: np.ndarray | None = None,
           k_tor: np.ndarray | None = None) -> np.ndarray:
    """12 x 12 local matrix from the planar blocks (x-z block given in planar (w, dw/dx) form)."""
    k = np.zeros((12, 12))
    for idx, blk in ((_AXIAL, k_ax), (_TORSION, k_tor), (_PLANE_XY, k_xy)):
        if blk is not None:
            k[np.ix_(idx, idx)] += blk
    if k_xz is not None:
        k[np.ix_(_PLANE_XZ, _PLANE_XZ)] += _S[:, None] * k_xz * _S[None, :]
    return k


def local_stiffness(l, E, G, A, Iy, Iz, J) -> np.ndarray:
    return _place(element_stiffness(l, E * Iz), element_stiffness(l, E * Iy),
                  _rod(E * A / l), _rod(G * J / l))


def local_mass(l, mu, rho_j) -> np.ndarray:
    planar = element_mass(l, mu)
    return _place(planar, planar, _rod_mass(mu * l), _rod_mass(rho_j * l))


def local_geometric_stiffness(l, compression) -> np.ndarray:
    kg = element_geometric_stiffness(l, compression)
    return _place(kg, kg)


def local_follower_correction(compression) -> np.ndarray:
    kc = element_follower_correction(compression)
    return _place(kc, kc)


# ---- assembly ----------------------------------------------------------------------------------
def _to_basic(k_local: np.ndarray, lam: np.ndarray, symmetric: bool = True) -> np.ndarray:
    """T' k T; symmetric matrices are symmetrised to remove the round-off of the product."""
    t = np.kron(np.eye(4), lam)
    k = t.T @ k_local @ t
    return 0.5 * (k + k.T) if symmetric else k


def _lumped(lumped_masses: Mapping | None, first_grid: int, n_nodes: int) -> sp.csr_matrix:
    diag = np.zeros(6 * n_nodes)
    for grid, values in (lumped_masses or {}).items():
        node = int(grid) - first_grid
        if not 0 <= node < n_nodes:
            raise InputError(f"beam3d: lumped_masses: grid {grid} is not a node of the beam "
                             f"(grids {first_grid}..{first_grid + n_nodes - 1})")
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.size != 4 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise InputError(f"beam3d: lumped_masses[{grid}] must be (mass, Ixx, Iyy, Izz), finite and "
                             f">= 0, got {np.asarray(values).tolist()}")
        diag[6 * node:6 * node + 6] += v[[0, 0, 0, 1, 2, 3]]
    return sp.diags(diag, format="csr")


def _assemble_all(lengths, lams, props, rho_j, axial):
    """K, M, K^g, K^cor of all elements in the basic frame, assembled (CSR)."""
    n_dof = 6 * (lengths.size + 1)
    k, m, kg, kc = [], [], [], []
    for e, (l, lam) in enumerate(zip(lengths, lams)):
        p = {name: float(values[e]) for name, values in props.items()}
        k.append(_to_basic(local_stiffness(l, p["E"], p["G"], p["A"], p["Iy"], p["Iz"], p["J"]), lam))
        m.append(_to_basic(local_mass(l, p["mass_per_length"], rho_j[e]), lam))
        kg.append(_to_basic(local_geometric_stiffness(l, axial[e]), lam))
        kc.append(_to_basic(local_follower_correction(axial[e]), lam, symmetric=False))
    return tuple(assemble_chain(blocks, 6, n_dof) for blocks in (k, m, kg, kc))


def _dof_table(xyz: np.ndarray, first_grid: int) -> DofTable:
    n_nodes = xyz.shape[0]
    grids = np.repeat(np.arange(first_grid, first_grid + n_nodes), 6)
    return DofTable(grids, np.tile(np.arange(1, 7), n_nodes), np.repeat(xyz, 6, axis=0))


def beam3d(*, nodes, E, G, A, Iy, Iz, J, mass_per_length, rotary_inertia=None,
           compression=0.0, orientation=None, first_grid: int = 1,
           lumped_masses: Mapping[int, tuple[float, float, float, float]] | None = None) -> StructuralModel:
    """Free-free 3D Euler-Bernoulli frame along the polyline ``nodes`` (n_nodes, 3), 6 DOF per node.

    ``E``, ``G``, ``A``, ``Iy``, ``Iz``, ``J``, ``mass_per_length`` and ``rotary_inertia`` (polar mass moment
    of inertia per length, default ``mass_per_length * (Iy + Iz) / A``) are one positive number or one per
    element. ``Iy`` bends in the local x-z plane, ``Iz`` in the local x-y plane; the local y axis follows
    ``orientation`` (a 3-vector off every element axis; default: the first of y, z, x and four diagonals
    at 30 degrees or more to every element). ``compression`` is the axial force N (> 0 in compression),
    one number or one per element. Grid ``first_grid + i`` is node i. ``lumped_masses`` maps a grid to
    (mass, Ixx, Iyy, Izz) added on its diagonal in the basic frame.
    """
    xyz = _check_nodes(nodes)
    first_grid = _check_first_grid(first_grid)
    lengths = _element_lengths(xyz, first_grid)
    n_el = lengths.size
    props = {name: _per_element(name, value, n_el) for name, value in (
        ("E", E), ("G", G), ("A", A), ("Iy", Iy), ("Iz", Iz), ("J", J),
        ("mass_per_length", mass_per_length))}
    rho_j = (props["mass_per_length"] * (props["Iy"] + props["Iz"]) / props["A"] if rotary_inertia is None
             else _per_element("rotary_inertia", rotary_inertia, n_el))
    axial = _per_element("compression", compression, n_el, positive=False)
    axes = np.diff(xyz, axis=0) / lengths[:, None]
    v = _orientation(orientation, axes)
    K, M, KG, KC = _assemble_all(lengths, [direction_cosines(a, v) for a in axes], props, rho_j, axial)
    M = (M + _lumped(lumped_masses, first_grid, xyz.shape[0])).tocsr()
    return StructuralModel(
        dofs=_dof_table(xyz, first_grid), mass=M, stiffness=K,
        geometric_stiffness={"dead": KG, "follower": KG.copy()}, follower_correction=KC,
        drawing=Drawing.of([(first_grid + e, first_grid + e + 1) for e in range(n_el)]),
        description=(f"3D beam, {n_el} elements, {xyz.shape[0]} nodes, length {float(lengths.sum())}, "
                     f"orientation {v.tolist()}, axial compression "
                     f"{axial.tolist() if np.ptp(axial) else float(axial[0])}"))
