"""Merging liquids into a structural model: the liquid's ERD-form stiffness, :func:`merge` (absolute
coordinates plus the ERD-form correction) and the rigid tank's wall as a structural model.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from .beam_tank import BeamLiquidModel
from .elements import _point
from .liquid import LiquidModel


def erd_form_stiffness(liquid: LiquidModel, point: Sequence[float], components: Sequence[int] = (1, 2, 3, 4, 5, 6)
                       ) -> sp.csr_matrix:
    """The liquid's (R + n)-square ERD-form stiffness on its own [w; f] rows, sparse (only the R border rows
    and columns are nonzero): dK_rr about ``point`` (:meth:`LiquidModel.erd_stiffness_rr`) and, for a wall
    mesh, the rotation-wall coupling dK_rm (:meth:`WallMeshLiquidModel.erd_coupling_rm`). :func:`merge`
    scatters the same into a model."""
    comps = tuple(int(c) for c in components)
    R, n = len(comps), len(liquid.w_set) + liquid.dofs.size
    blocks = [[sp.csr_matrix(liquid.erd_stiffness_rr(point, comps)), None], [None, sp.csr_matrix((n, n))]]
    if hasattr(liquid, "erd_coupling_rm"):
        B = sp.csr_matrix(liquid.erd_coupling_rm(comps))
        B = sp.hstack([B, sp.csr_matrix((R, n - B.shape[1]))])
        blocks[0][1], blocks[1][0] = B, B.T
    return sp.bmat(blocks, format="csr", dtype=float)


@dataclass
class MergedModel:
    """A structural model with liquids added, in absolute coordinates (plus an optional ERD-form K_rr)."""

    dofs: DofTable
    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    geometric_stiffness: dict
    follower_correction: "sp.csr_matrix | None"
    fluid_set: list
    wet_set: list
    erd_stiffness: "sp.csr_matrix | None" = None
    erd_point: "np.ndarray | None" = None
    erd_components: tuple = (1, 2, 3, 4, 5, 6)
    liquids: list = field(default_factory=list)

    def to_model(self):
        from ..analysis import Model
        return Model(self.dofs, self.mass, self.stiffness, dict(self.geometric_stiffness),
                     self.follower_correction, erd_mass=None, erd_stiffness=self.erd_stiffness,
                     fluid_set=list(self.fluid_set))


def merge(structural_model, liquids, erd_point: Sequence[float] | None = None,
          erd_components: Sequence[int] = (1, 2, 3, 4, 5, 6)) -> MergedModel:
    """Add one or more :class:`LiquidModel` to a structural model (absolute coordinates).

    Each liquid's [w; f] matrices are scattered onto its grid's 6 DOF (which must be in the model, at the
    liquid's ``grid_position``; for a :class:`BeamLiquidModel` the DOF of the beam nodes it spans, at their
    positions; several tanks on one beam may share nodes, their entries add) and onto new surface-grid rows
    appended to the DOF table. With
    ``erd_point`` given and off a liquid's grid, its ERD-form K_rr correction is returned as an
    (R+N)-square ``erd_stiffness`` for :class:`freefree.analysis.Model` (same ERD point and components
    must then be used in the analysis).
    """
    if isinstance(liquids, LiquidModel):
        liquids = [liquids]
    dofs0 = structural_model.dofs
    n0 = dofs0.size
    grids, comps, xyz = [dofs0.grid], [dofs0.component], [dofs0.xyz]
    total = n0 + sum(lq.dofs.size for lq in liquids)
    rows_all, cols_all, mv, kv = [], [], [], []
    offset = n0
    fluid_set, wet_set = [], []
    for lq in liquids:
        w_rows = lq.check_structure(dofs0)
        rows = np.concatenate([w_rows, offset + np.arange(lq.dofs.size)])
        R_, C_ = np.meshgrid(rows, rows, indexing="ij")
        rows_all.append(R_.ravel())
        cols_all.append(C_.ravel())
        mv.append(lq.mass.ravel())
        kv.append(lq.stiffness.ravel())
        grids.append(lq.dofs.grid), comps.append(lq.dofs.component), xyz.append(lq.dofs.xyz)
        fluid_set += lq.f_set
        wet_set += [d for d in lq.w_set if d not in wet_set]      # tanks on one beam share nodes
        offset += lq.dofs.size
    try:
        dofs = DofTable(np.concatenate(grids), np.concatenate(comps), np.concatenate(xyz))
    except InputError as exc:
        raise InputError(f"merge: the surface grids clash with the structural grids ({exc})") from None
    r, c = np.concatenate(rows_all), np.concatenate(cols_all)

    def grow(A):
        A = sp.csr_matrix(A)
        return sp.csr_matrix((A.data, A.indices, A.indptr), shape=(n0, n0)).tocoo()

    def combined(A, vals):
        Ac = grow(A)
        return sp.csr_matrix((np.concatenate([Ac.data, np.concatenate(vals)]),
                              (np.concatenate([Ac.row, r]), np.concatenate([Ac.col, c]))), shape=(total, total))

    def padded(A):
        if A is None:
            return None
        Ac = grow(A)
        return sp.csr_matrix((Ac.data, (Ac.row, Ac.col)), shape=(total, total))

    mass = combined(structural_model.mass, mv)
    stiffness = combined(structural_model.stiffness, kv)
    geo = {k: padded(v) for k, v in (structural_model.geometric_stiffness or {}).items()}
    erd = None
    comps_t = tuple(int(x) for x in erd_components)
    if erd_point is not None:
        R = len(comps_t)
        erd = sp.lil_matrix((R + total, R + total))
        for lq in liquids:                       # K_rr about the ERD point; coupling (3): rotation-wall terms
            E = erd_form_stiffness(lq, erd_point, comps_t)
            erd[:R, :R] = erd[:R, :R].toarray() + E[:R, :R].toarray()
            B = E[:R, R:R + len(lq.w_set)].toarray()
            if np.abs(B).max(initial=0.0) > 0:
                cols = R + lq.check_structure(dofs0)
                erd[:R, cols] = erd[:R, cols].toarray() + B
                erd[cols, :R] = erd[cols, :R].toarray() + B.T
        erd = erd.tocsr() if erd.nnz else None
    return MergedModel(dofs, mass, stiffness, geo, padded(structural_model.follower_correction), fluid_set,
                       wet_set, erd, None if erd_point is None else np.asarray(erd_point, float), comps_t,
                       list(liquids))


def rigid_tank(liquid: LiquidModel, wall_mass: float = 0.0, wall_cg: Sequence[float] | None = None,
               wall_inertia_cg=None):
    """A rigid tank: structural grid ``liquid.grid`` at ``liquid.grid_position`` carrying the tank's wall mass
    as a rigid body (mass, c.g. ``wall_cg`` (absolute, default the grid), inertia about that c.g.: a 3x3
    matrix or its diagonal) and no stiffness; returns a StructuralModel with the grid's 6 DOF."""
    from ..builders.common import StructuralModel
    if isinstance(liquid, BeamLiquidModel):
        raise InputError("rigid_tank: the liquid rides on a beam (beam_tank_liquid); give the tank's wall mass "
                         "to the beam model instead")
    try:
        m = float(wall_mass)
    except (TypeError, ValueError):
        m = float("nan")
    if not np.isfinite(m) or m < 0:
        raise InputError(f"rigid_tank: wall_mass must be a finite number >= 0, got {wall_mass!r}")
    c = liquid.grid_position if wall_cg is None else _point("wall_cg", wall_cg)
    I = np.zeros((3, 3)) if wall_inertia_cg is None else np.asarray(wall_inertia_cg, dtype=float)
    if I.shape == (3,):
        I = np.diag(I)
    if I.shape != (3, 3) or not np.all(np.isfinite(I)) or np.any(np.linalg.eigvalsh(0.5 * (I + I.T)) < 0):
        raise InputError("rigid_tank: wall_inertia_cg must be a finite positive semi-definite 3x3 matrix "
                         "(or its diagonal)")
    r = c - liquid.grid_position
    cross = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    T = np.block([[np.eye(3), -cross], [np.zeros((3, 3)), np.eye(3)]])     # motion of the c.g. from the grid
    Mw = T.T @ np.block([[m * np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), 0.5 * (I + I.T)]]) @ T
    dofs = DofTable(np.full(6, liquid.grid), np.arange(1, 7), np.tile(liquid.grid_position, (6, 1)))
    return StructuralModel(dofs, sp.csr_matrix(Mw), sp.csr_matrix((6, 6)),
                           description=f"rigid tank grid {liquid.grid}, wall mass {m}")
