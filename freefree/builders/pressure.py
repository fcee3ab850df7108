"""The load stiffness of a pressure on the faces of a mesh (the follower correction K^cor of a pressure).

A pressure p acts on a bilinear quadrilateral face x(xi, eta) = sum_a N_a x_a against its normal; the nodal
loads are those of the *deformed* face (a follower load):

    f_a = -p int N_a (x_xi x x_eta) dxi deta

Their change under nodal displacements u_b, with x_xi -> x_xi + sum_b N_b,xi u_b (and eta alike), is
linear in u; as a stiffness (the equations read (K + K^cor) u = f):

    K^cor_ab = -d f_a / d u_b = p int N_a (N_b,eta skew(x_xi) - N_b,xi skew(x_eta)) dxi deta

with skew(v) w = v x w. On an open surface K^cor is nonsymmetric; on a closed surface under one pressure
it is symmetric (the pressure's work is then the potential p V of the enclosed volume). 2 x 2 Gauss points
integrate it exactly (the integrand is bilinear in xi, eta times linear). The pressure may vary over a face
(one value per Gauss point); K^cor is then that of a pressure field attached to the face's material points.

:func:`pressure_loads` gives the loads f_a themselves. On a shell mesh (6 DOF per node, translations first)
both take ``dof_of_node=translation_dofs(n_nodes)`` and ``n_dof=6 n_nodes``: the pressure loads and K^cor
act on the translations only, the rotations get no load and no load stiffness (a pressure on the mid-surface
does no work in a rotation of the normal).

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


def translation_dofs(n_nodes: int, dof_per_node: int = 6) -> np.ndarray:
    """N x 3 global indices of each node's x, y, z translations in a model with ``dof_per_node`` DOF per node,
    translations first (the shells' and 3D beams' layout: 6 per node, u_x u_y u_z theta_x theta_y theta_z).

    >>> translation_dofs(2).tolist()
    [[0, 1, 2], [6, 7, 8]]
    """
    if dof_per_node < 3:
        raise InputError(f"translation_dofs: a node needs at least 3 DOF, got {dof_per_node}")
    return dof_per_node * np.arange(int(n_nodes))[:, None] + np.arange(3)[None, :]


def _faces_and_pressure(xyz, faces, pressure, who: str):
    """Checked (xyz, faces, F x 4 pressure at the 2 x 2 Gauss points of each face)."""
    xyz = np.asarray(xyz, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 4:
        raise InputError(f"{who} faces: expected an F x 4 array of node indices, got shape {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(xyz)):
        raise InputError(f"{who} faces: a node index is outside the node list")
    p = np.asarray(pressure, dtype=float)
    F = len(faces)
    if p.ndim == 1 and p.size == F:
        p = p[:, None]
    elif not (p.ndim == 0 or (p.ndim == 2 and p.shape == (F, 4))):
        raise InputError(f"pressure: expected one value, one per face ({F}) or one per face and Gauss point "
                         f"({F} x 4), got shape {p.shape}")
    p = np.broadcast_to(p, (F, 4))
    if not np.all(np.isfinite(p)):
        raise InputError("pressure: expected finite values")
    return xyz, faces, p


def _gauss_points(P: np.ndarray):
    """For each 2 x 2 Gauss point k (xi outer, eta inner, as the shell element): k, N (4), N_xi, N_eta (4) and
    the tangents x_xi, x_eta (F x 3) of the faces P (F x 4 x 3)."""
    k = 0
    for xi in _GAUSS:
        for eta in _GAUSS:
            N = 0.25 * (1 + _XI * xi) * (1 + _ETA * eta)
            dxi = 0.25 * _XI * (1 + _ETA * eta)
            deta = 0.25 * _ETA * (1 + _XI * xi)
            yield k, N, dxi, deta, np.einsum("a,fak->fk", dxi, P), np.einsum("a,fak->fk", deta, P)
            k += 1


def _dof_layout(xyz, dof_of_node, n_dof):
    if dof_of_node is None:
        dof_of_node = 3 * np.arange(len(xyz))[:, None] + np.arange(3)[None, :]
    return np.asarray(dof_of_node), 3 * len(xyz) if n_dof is None else int(n_dof)


def pressure_loads(xyz: np.ndarray, faces: np.ndarray, pressure, *, n_dof: int | None = None,
                   dof_of_node=None) -> np.ndarray:
    """The consistent nodal loads f_a = -int p N_a (x_xi x x_eta) dxi deta of the pressure ``pressure`` on
    the quadrilateral ``faces`` (orientation, ``dof_of_node`` and ``n_dof`` as in
    :func:`pressure_load_stiffness`): one value, one per face, or one per face and 2 x 2 Gauss point (F x 4,
    xi outer, eta inner: a pressure varying over the face, e.g. hydrostatic; exact for a pressure linear in
    the coordinates). For one pressure on a closed surface the loads have zero resultant and zero moment.

    >>> import numpy as np
    >>> xyz = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0.0]])
    >>> pressure_loads(xyz, np.array([[0, 1, 2, 3]]), 10.0).reshape(4, 3)[:, 2].round(12).tolist()  # -p A / 4
    [-5.0, -5.0, -5.0, -5.0]
    """
    xyz, faces, p = _faces_and_pressure(xyz, faces, pressure, "pressure_loads")
    dof_of_node, n = _dof_layout(xyz, dof_of_node, n_dof)
    fe = np.zeros((len(faces), 4, 3))
    for k, N, _, _, x_xi, x_eta in _gauss_points(xyz[faces]):
        fe -= p[:, k, None, None] * N[None, :, None] * np.cross(x_xi, x_eta)[:, None, :]
    f = np.zeros(n)
    np.add.at(f, dof_of_node[faces].ravel(), fe.ravel())
    return f


def pressure_load_stiffness(xyz: np.ndarray, faces: np.ndarray, pressure, *, n_dof: int | None = None,
                            dof_of_node=None) -> sp.csr_matrix:
    """K^cor (3 translations per node) of the pressure ``pressure`` (one value, one per face, or one per face
    and Gauss point as in :func:`pressure_loads`) on the quadrilateral ``faces`` (F x 4 node indices,
    counter-clockwise seen from the side the normal points to: the pressure pushes against that normal).

    ``dof_of_node`` (N x 3 global DOF indices of each node's x, y, z translations; default 3 i + j) and
    ``n_dof`` (default 3 N) place it in a model with other DOF (rotations of shells, scalar points): for a
    shell mesh, ``dof_of_node=translation_dofs(len(xyz))`` and ``n_dof=6 * len(xyz)``. The shells' quads
    have outward normals, so an internal pressure p0 is ``pressure=-p0`` on them."""
    xyz, faces, p = _faces_and_pressure(xyz, faces, pressure, "pressure")
    Ke = np.zeros((len(faces), 4, 3, 4, 3))
    for k, N, dxi, deta, x_xi, x_eta in _gauss_points(xyz[faces]):
        S_xi, S_eta = _skew(x_xi), _skew(x_eta)           # F x 3 x 3
        # K_ab = p N_a (N_b,eta skew(x_xi) - N_b,xi skew(x_eta))
        Ke += p[:, k, None, None, None, None] * np.einsum(
            "a,fbij->faibj", N, np.einsum("b,fij->fbij", deta, S_xi) - np.einsum("b,fij->fbij", dxi, S_eta))
    dof_of_node, n = _dof_layout(xyz, dof_of_node, n_dof)
    dofs = dof_of_node[faces]                                 # F x 4 x 3
    rows = np.broadcast_to(dofs[:, :, :, None, None], Ke.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, None, :, :], Ke.shape).ravel()
    Kc = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))
    Kc.eliminate_zeros()
    return Kc
