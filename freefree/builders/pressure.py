"""The load stiffness of a pressure on the faces of a mesh (the follower correction K^cor of a pressure).

A pressure p acts on a bilinear quadrilateral face x(xi, eta) = sum_a N_a x_a against its normal; the nodal
loads are those of the *deformed* face (a follower load):

    f_a = -p int N_a (x_xi x x_eta) dxi deta

Their change under nodal displacements u_b, with x_xi -> x_xi + sum_b N_b,xi u_b (and eta alike), is
linear in u; as a stiffness (the equations read (K + K^cor) u = f):

    K^cor_ab = -d f_a / d u_b = p int N_a (N_b,eta skew(x_xi) - N_b,xi skew(x_eta)) dxi deta

with skew(v) w = v x w. On an open surface K^cor is nonsymmetric; on a closed surface under one pressure
it is symmetric (the pressure's work is then the potential p V of the enclosed volume). 2 x 2 Gauss points
integrate it exactly (the integrand is bilinear in xi, eta times linear).

Example: a closed unit cube under pressure: K^cor is symmetric.

>>> import numpy as np
>>> xyz = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])
>>> faces = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
>>> Kc = pressure_load_stiffness(xyz, faces, 1.0e5).toarray()
>>> bool(np.allclose(Kc, Kc.T, atol=1e-9 * abs(Kc).max()))
True
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError

_GAUSS = np.array([-1.0, 1.0]) / np.sqrt(3.0)
_XI = np.array([-1.0, 1.0, 1.0, -1.0])
_ETA = np.array([-1.0, -1.0, 1.0, 1.0])


def _skew(v: np.ndarray) -> np.ndarray:
    """skew(v) for an array of vectors (..., 3) -> (..., 3, 3), skew(v) w = v x w."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def pressure_load_stiffness(xyz: np.ndarray, faces: np.ndarray, pressure, *, n_dof: int | None = None,
                            dof_of_node=None) -> sp.csr_matrix:
    """K^cor (3 translations per node) of the pressure ``pressure`` (one value, or one per face) on the
    quadrilateral ``faces`` (F x 4 node indices, counter-clockwise seen from the side the normal points
    to: the pressure pushes against that normal).

    ``dof_of_node`` (N x 3 global DOF indices of each node's x, y, z translations; default 3 i + j) and
    ``n_dof`` (default 3 N) place it in a model with other DOF (rotations of shells, scalar points)."""
    xyz = np.asarray(xyz, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 4:
        raise InputError(f"pressure faces: expected an F x 4 array of node indices, got shape {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(xyz)):
        raise InputError("pressure faces: a node index is outside the node list")
    p = np.asarray(pressure, dtype=float)
    if p.ndim > 1 or (p.ndim == 1 and p.size != len(faces)):
        raise InputError(f"pressure: expected one value or one per face ({len(faces)}), got shape {p.shape}")
    p = np.broadcast_to(p, (len(faces),))
    if not np.all(np.isfinite(p)):
        raise InputError("pressure: expected finite values")
    P = xyz[faces]                                            # F x 4 x 3
    Ke = np.zeros((len(faces), 4, 3, 4, 3))
    for xi in _GAUSS:
        for eta in _GAUSS:
            N = 0.25 * (1 + _XI * xi) * (1 + _ETA * eta)      # 4
            dxi = 0.25 * _XI * (1 + _ETA * eta)
            deta = 0.25 * _ETA * (1 + _XI * xi)
            x_xi = np.einsum("a,fak->fk", dxi, P)
            x_eta = np.einsum("a,fak->fk", deta, P)
            S_xi, S_eta = _skew(x_xi), _skew(x_eta)           # F x 3 x 3
            # K_ab = p N_a (N_b,eta skew(x_xi) - N_b,xi skew(x_eta))
            Ke += p[:, None, None, None, None] * np.einsum(
                "a,fbij->faibj", N, np.einsum("b,fij->fbij", deta, S_xi) - np.einsum("b,fij->fbij", dxi, S_eta))
    if dof_of_node is None:
        dof_of_node = 3 * np.arange(len(xyz))[:, None] + np.arange(3)[None, :]
    dof_of_node = np.asarray(dof_of_node)
    n = 3 * len(xyz) if n_dof is None else int(n_dof)
    dofs = dof_of_node[faces]                                 # F x 4 x 3
    rows = np.broadcast_to(dofs[:, :, :, None, None], Ke.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, None, :, :], Ke.shape).ravel()
    return sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))
