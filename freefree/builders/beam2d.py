"""Planar Euler-Bernoulli beam along x, bending in the x-y plane (docs/method.md sections 6 and 8).

DOF per node: translation y (component 2) and rotation about z (component 6). Element matrices for
length l, mass per length mu, bending stiffness EI and axial force N (N > 0 in compression,
docs/method.md section 6), DOF order (y1, th1, y2, th2):

  M_e   = mu l / 420 [[156, 22l, 54, -13l], [22l, 4l^2, 13l, -3l^2], [54, 13l, 156, -22l], [-13l, -3l^2, -22l, 4l^2]]
  K_e   = EI / l^3 [[12, 6l, -12, 6l], [6l, 4l^2, -6l, 2l^2], [-12, -6l, 12, -6l], [6l, 2l^2, -6l, 4l^2]]
  K^g_e = -N / (30 l) [[36, 3l, -36, 3l], [3l, 4l^2, -3l, -l^2], [-36, -3l, 36, -3l], [3l, -l^2, -3l, 4l^2]]
  K^cor_e = -N [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, -1], [0, 0, 0, 0]]   (follower loads, nonsymmetric)

Example: the paper's benchmark beam (10 elements, 1 m, 10 kg/m, EI = 1000, 2000 N compression)

>>> m = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
>>> m.mass.shape, len(m.dofs)
((22, 22), 22)
"""
from __future__ import annotations

import numpy as np

from ..dofsets import DofTable
from ..errors import InputError
from ..formats.drawing import Drawing
from .common import StructuralModel, assemble_chain


def element_mass(l: float, mu: float) -> np.ndarray:
    """Consistent mass of a planar beam element, DOF (y1, th1, y2, th2)."""
    return mu * l / 420.0 * np.array([
        [156, 22 * l, 54, -13 * l],
        [22 * l, 4 * l * l, 13 * l, -3 * l * l],
        [54, 13 * l, 156, -22 * l],
        [-13 * l, -3 * l * l, -22 * l, 4 * l * l]])


def element_stiffness(l: float, EI: float) -> np.ndarray:
    """Bending stiffness of a planar Euler-Bernoulli element, DOF (y1, th1, y2, th2)."""
    return EI / l**3 * np.array([
        [12, 6 * l, -12, 6 * l],
        [6 * l, 4 * l * l, -6 * l, 2 * l * l],
        [-12, -6 * l, 12, -6 * l],
        [6 * l, 2 * l * l, -6 * l, 4 * l * l]])


def element_geometric_stiffness(l: float, compression: float) -> np.ndarray:
    """K^g of docs/method.md section 6 for axial force N = ``compression`` (> 0 compresses)."""
    return -compression / (30.0 * l) * np.array([
        [36, 3 * l, -36, 3 * l],
        [3 * l, 4 * l * l, -3 * l, -l * l],
        [-36, -3 * l, 36, -3 * l],
        [3 * l, -l * l, -3 * l, 4 * l * l]])


def element_follower_correction(compression: float) -> np.ndarray:
    """K^cor of docs/method.md section 6: with K^g it removes the residual forces of a rigid rotation."""
    k = np.zeros((4, 4))
    k[0, 1] = -compression
    k[2, 3] = compression
    return k


def planar_beam(*, n_elements: int, length: float, mass_per_length: float, EI: float,
                compression: float | np.ndarray = 0.0, origin: float = 0.0,
                first_grid: int = 1) -> StructuralModel:
    """Free-free planar beam on the x axis from ``origin`` to ``origin + length``.

    ``compression`` is the axial force N (> 0 in compression), one value or one per element. It gives
    ``geometric_stiffness["dead"]`` and ``geometric_stiffness["follower"]`` (the same K^g: what differs is
    whether K^cor is added) and ``follower_correction`` K^cor. Grids are numbered from ``first_grid``
    at x = origin.
    """
    if n_elements < 1:
        raise InputError(f"planar_beam: n_elements must be >= 1, got {n_elements}")
    for name, value in (("length", length), ("mass_per_length", mass_per_length), ("EI", EI)):
        if not np.isfinite(value) or value <= 0:
            raise InputError(f"planar_beam: {name} must be a positive number, got {value}")
    axial = np.broadcast_to(np.asarray(compression, dtype=float), (n_elements,))
    if not np.all(np.isfinite(axial)):
        raise InputError("planar_beam: compression must be finite")
    l = length / n_elements
    n_nodes = n_elements + 1
    n_dof = 2 * n_nodes
    grids = np.repeat(np.arange(first_grid, first_grid + n_nodes), 2)
    comps = np.tile([2, 6], n_nodes)
    x = origin + l * np.arange(n_nodes)
    xyz = np.column_stack([np.repeat(x, 2), np.zeros(n_dof), np.zeros(n_dof)])
    dofs = DofTable(grids, comps, xyz)
    M = assemble_chain([element_mass(l, mass_per_length)] * n_elements, 2, n_dof)
    K = assemble_chain([element_stiffness(l, EI)] * n_elements, 2, n_dof)
    KG = assemble_chain([element_geometric_stiffness(l, n) for n in axial], 2, n_dof)
    KC = assemble_chain([element_follower_correction(n) for n in axial], 2, n_dof)
    return StructuralModel(
        dofs=dofs, mass=M, stiffness=K,
        geometric_stiffness={"dead": KG, "follower": KG.copy()},
        follower_correction=KC,
        drawing=Drawing.of([(first_grid + e, first_grid + e + 1) for e in range(n_elements)]),
        description=(f"planar beam, {n_elements} elements, length {length}, mass/length {mass_per_length}, "
                     f"EI {EI}, axial compression {axial.tolist() if np.ptp(axial) else float(axial[0])}"))
