"""Assembly of substructures (full models or Craig-Bampton models, :mod:`freefree.cb`) into one system.

Substructures (full models, or :class:`CBModel`) are joined at the physical DOF they share: DOF (grid,
component) with the same grid id are the same DOF, and the grid must sit at the same coordinates in every
substructure (else :class:`InputError` naming the grid and both positions). The matrices are summed into the
system matrices. Each modal (q) coordinate of a CB substructure is a scalar point (component 0) with its own
grid ``MODAL_GRID_BASE + MODAL_GRID_STRIDE * k + j`` (k the substructure's position in the list, j = 1.. the
mode), at the substructure's reference point; these rows are listed in ``Assembly.modal_rows``. Scalar
points do not move under rigid motion, so :func:`freefree.erd.rigid_body_vectors` has zero rows there. That
is exact for a structure: its constraint modes carry its rigid-body motions (K X = 0 gives Psi X_b = X_i).
A part whose K does not vanish on rigid motions (a liquid's gravity stiffness: the constraint modes let the
free surface relax, level, while the tank turns) also needs its modal coordinates to move,

    X_q = (Phi' M_ii Phi)^-1 Phi' M_ii (X_i - Psi X_b)     (about the origin),

so that T [X_b; X_q] is the rigid motion. The missed shapes X_i - Psi X_b (the surface's tilt) join q as
residual vectors (modal truncation augmentation, ``CBModel.n_rigid_residual``; dropped as dependent when
every mode is kept), so X_q is exact however many modes are kept: K_rr keeps -m g h and the rigid-body mass
is the whole part's. ``CBModel.rigid_q`` holds X_q (None where it vanishes) and
``Assembly.modal_rigid`` the system's rows of it, which the ERD transformation adds
(:func:`freefree.erd.rigid_transfer` moves them to the ERD point).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from .cb import MODAL_GRID_BASE, MODAL_GRID_STRIDE, CBModel
from .dofsets import DofTable
from .erd import rigid_body_vectors
from .errors import InputError


@dataclass
class Substructure:
    """A full substructure (K, M in absolute coordinates on ``dofs``) or a CB model (``cb``)."""

    name: str
    K: object = None
    M: object = None
    dofs: DofTable | None = None
    cb: CBModel | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class Assembly:
    """The assembled system. ``maps[name]`` gives, for each DOF of that substructure in its own order
    (for a CB model: boundary DOF then q), the system row; ``modal_rows`` the rows of modal coordinates."""

    K: sp.csr_matrix
    M: sp.csr_matrix
    dofs: DofTable
    maps: dict
    modal_rows: np.ndarray
    extra: dict
    substructures: dict
    modal_rigid: sp.csr_matrix | None = None      # N x 6: X_q rows of the modal coordinates (about the origin)

    def rigid_body_vectors(self, point: Sequence[float], components=(1, 2, 3, 4, 5, 6)) -> sp.csr_matrix:
        """Geometric rigid-body vectors of the system (zero at the modal scalar points)."""
        return rigid_body_vectors(self.dofs, point, components)

    def substructure_response(self, name: str, x: np.ndarray) -> np.ndarray:
        """The substructure's coordinates (rows of its own matrices) from system coordinates x."""
        if name not in self.maps:
            raise InputError(f"assembly: no substructure named {name!r} (have {sorted(self.maps)})")
        return x[self.maps[name]]

    def interface_force(self, name: str, x: np.ndarray, xdd: np.ndarray) -> np.ndarray:
        """Boundary forces of a CB substructure from system displacements x and accelerations xdd."""
        sub = self.substructures[name]
        if sub.cb is None:
            K = sp.csr_matrix(sub.K)
            M = sp.csr_matrix(sub.M)
            return np.asarray(M @ self.substructure_response(name, xdd) + K @ self.substructure_response(name, x))
        return sub.cb.interface_force(self.substructure_response(name, x), self.substructure_response(name, xdd))


def _normalise_sub(k: int, entry) -> Substructure:
    if isinstance(entry, Substructure):
        return entry
    if isinstance(entry, (tuple, list)):
        if len(entry) == 2 and isinstance(entry[1], CBModel):
            return Substructure(name=str(entry[0]), cb=entry[1])
        if len(entry) == 4:
            return Substructure(name=str(entry[0]), K=entry[1], M=entry[2], dofs=entry[3])
        if len(entry) == 5:
            return Substructure(name=str(entry[0]), K=entry[1], M=entry[2], dofs=entry[3], extra=dict(entry[4]))
    raise InputError(f"assemble: substructure {k}: expected (name, K, M, dofs), (name, CBModel) or a "
                     "Substructure")


def assemble(substructures: Sequence, *, position_tol: float = 1e-6) -> Assembly:
    """Assemble substructures matched at their shared grids (by id and coordinates).

    ``substructures``: a list of (name, K, M, DofTable) (full models in absolute coordinates), (name, CBModel)
    or :class:`Substructure`. Grids of different substructures with the same id are the same point: their
    coordinates must agree within ``position_tol`` times (1 + |coordinates|), else an :class:`InputError`
    names the grid and both positions. Matrices named in ``Substructure.extra`` (or ``CBModel.extra``) are
    assembled into ``Assembly.extra`` under the same name (substructures without one contribute zero).
    """
    subs = [_normalise_sub(k, s) for k, s in enumerate(substructures)]
    if not subs:
        raise InputError("assemble: no substructures given")
    names = [s.name for s in subs]
    if len(set(names)) != len(names):
        raise InputError(f"assemble: substructure names must be unique, got {names}")
    grid_pos: dict[int, tuple[np.ndarray, str]] = {}
    sys_index: dict[tuple[int, int], int] = {}
    g_list, c_list, x_list = [], [], []
    modal: list[int] = []
    maps = {}
    parts = []
    for k, s in enumerate(subs):
        if s.cb is not None:
            cb = s.cb
            phys = cb.boundary
            mod = cb.modal_dofs(MODAL_GRID_BASE + MODAL_GRID_STRIDE * k + 1)
            if cb.n_q >= MODAL_GRID_STRIDE:
                raise InputError(f"assemble: {s.name}: more than {MODAL_GRID_STRIDE - 1} modal coordinates")
            K, M = sp.csr_matrix(cb.K), sp.csr_matrix(cb.M)
            extra = dict(cb.extra)
            extra.update(s.extra)
        else:
            if s.dofs is None or s.K is None or s.M is None:
                raise InputError(f"assemble: substructure {s.name!r} needs K, M and a DOF table")
            phys, mod = s.dofs, None
            K, M = sp.csr_matrix(s.K, dtype=float), sp.csr_matrix(s.M, dtype=float)
            extra = dict(s.extra)
        n_s = phys.size + (0 if mod is None else mod.size)
        for what, A in (("stiffness", K), ("mass", M)):
            if A.shape != (n_s, n_s):
                raise InputError(f"assemble: {s.name}: {what} is {A.shape}, expected {n_s} x {n_s}")
        rows = np.empty(n_s, dtype=np.int64)
        for r in range(phys.size):
            g, c, xyz = int(phys.grid[r]), int(phys.component[r]), phys.xyz[r]
            if g >= MODAL_GRID_BASE:
                raise InputError(f"assemble: {s.name}: grid {g} is in the range reserved for modal "
                                 f"coordinates (>= {MODAL_GRID_BASE})")
            if g in grid_pos:
                p0, owner = grid_pos[g]
                if np.any(np.abs(p0 - xyz) > position_tol * (1.0 + np.abs(p0))) and owner != s.name:
                    raise InputError(f"assemble: grid {g} is at {p0.tolist()} in substructure {owner!r} but at "
                                     f"{xyz.tolist()} in substructure {s.name!r}")
            else:
                grid_pos[g] = (xyz.copy(), s.name)
            key = (g, c)
            if key not in sys_index:
                sys_index[key] = len(g_list)
                g_list.append(g), c_list.append(c), x_list.append(xyz)
            rows[r] = sys_index[key]
        if mod is not None:
            for j in range(mod.size):
                rows[phys.size + j] = len(g_list)
                modal.append(len(g_list))
                g_list.append(int(mod.grid[j])), c_list.append(0), x_list.append(mod.xyz[j])
        maps[s.name] = rows
        parts.append((rows, K, M, extra))
    n = len(g_list)

    def scatter(pairs) -> sp.csr_matrix:
        rr, cc, vv = [], [], []
        for rows, A in pairs:
            coo = sp.coo_matrix(A)
            rr.append(rows[coo.row]), cc.append(rows[coo.col]), vv.append(coo.data)
        if not rr:
            return sp.csr_matrix((n, n))
        return sp.csr_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=(n, n))

    Ks = scatter([(r, K) for r, K, _, _ in parts])
    Ms = scatter([(r, M) for r, _, M, _ in parts])
    extra_names = sorted({key for *_, e in parts for key in e})
    extra_sys = {key: scatter([(r, e[key]) for r, _, _, e in parts if key in e]) for key in extra_names}
    return Assembly(K=Ks, M=Ms, dofs=DofTable(g_list, c_list, x_list), maps=maps,
                    modal_rows=np.asarray(modal, dtype=np.int64), extra=extra_sys,
                    substructures={s.name: s for s in subs}, modal_rigid=_system_modal_rigid(subs, maps, n))


def _system_modal_rigid(subs, maps: dict, n: int) -> sp.csr_matrix | None:
    """The system's N x 6 rows of X_q (about the origin) from the CB substructures that have them."""
    blocks = [(maps[s.name][s.cb.n_boundary:], s.cb.rigid_q) for s in subs
              if s.cb is not None and s.cb.rigid_q is not None]
    if not blocks:
        return None
    rows = np.concatenate([np.repeat(r, 6) for r, _ in blocks])
    cols = np.concatenate([np.tile(np.arange(6), r.size) for r, _ in blocks])
    vals = np.concatenate([np.asarray(X, dtype=float).reshape(-1) for _, X in blocks])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, 6))


__all__ = ["Substructure", "Assembly", "assemble"]
