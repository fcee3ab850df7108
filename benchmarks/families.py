"""Three families of free-free models with pendulum modes, for the factorization and eigen benchmarks.

- ``hex``: the solid block of :mod:`benchmarks.models` (trilinear hexahedra), axial compression stress;
- ``truss``: a 3D lattice of bars along the axes and the face diagonals of every cubic cell (each face
  triangulated, so the lattice has only the six rigid-body mechanisms), its vertical bars compressed;
- ``shell``: a cylinder of flat shell quads (membrane + MITC4 bending, 6 DOF per node) under a uniform
  axial membrane compression N_zz.

Each is an :class:`ErdCase`: the model, the ERD settings (ERD point at the base centre, a determinate
3-2-1 c-set on the base) and the prestress name ``dead``, whose geometric stiffness gives two pendulum
modes. ``family_for_dofs(name, n)`` sizes a model to about n DOF.

Geometric stiffness of a compressed member (force N < 0, length L, direction e) or of a membrane under
N_zz, on the translations u of each node (the initial-stress matrix of the Green-Lagrange strain):

    bar:       K^g = N / L (I - e e') [[1, -1], [-1, 1]]
    membrane:  K^g_ab = N_zz int (dN_a / dz)(dN_b / dz) dA  (x) I_3
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from freefree.analysis import ErdSettings, Model  # noqa: E402
from freefree.dofsets import DofTable  # noqa: E402

FAMILIES = ("hex", "truss", "shell")


@dataclass
class ErdCase:
    name: str
    model: Model
    erd: ErdSettings


def _hex(n_dof: int) -> ErdCase:
    from benchmarks.models import hex_block_for_dofs
    s = hex_block_for_dofs(n_dof)
    lx, ly = s.xyz[:, 0].max(), s.xyz[:, 1].max()
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"dead": s.KG})
    return ErdCase("hex", model, ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), s.cset))


def truss_lattice(nx: int, ny: int, nz: int, *, h: float = 1.0, E: float = 7.0e10, A: float = 1.0e-3,
                  rho: float = 2700.0, compression: float = 2.0e4) -> ErdCase:
    """An nx x ny x nz lattice of cubic cells (edge h) of bars along the axes and both diagonals of every
    cell face; consistent bar mass; the bars along z carry the axial force -compression."""
    px, py, pz = nx + 1, ny + 1, nz + 1
    idx = np.arange(px * py * pz).reshape(pz, py, px)
    pairs = []

    def link(a, b):
        pairs.append(np.column_stack([a.ravel(), b.ravel()]))

    link(idx[:, :, :-1], idx[:, :, 1:])
    link(idx[:, :-1, :], idx[:, 1:, :])
    link(idx[:-1, :, :], idx[1:, :, :])
    link(idx[:, :-1, :-1], idx[:, 1:, 1:])          # xy faces
    link(idx[:, 1:, :-1], idx[:, :-1, 1:])
    link(idx[:-1, :, :-1], idx[1:, :, 1:])          # xz faces
    link(idx[1:, :, :-1], idx[:-1, :, 1:])
    link(idx[:-1, :-1, :], idx[1:, 1:, :])          # yz faces
    link(idx[1:, :-1, :], idx[:-1, 1:, :])
    bars = np.vstack(pairs)
    iz, iy, ix = np.unravel_index(np.arange(idx.size), idx.shape)
    xyz = h * np.column_stack([ix, iy, iz]).astype(float)
    d = xyz[bars[:, 1]] - xyz[bars[:, 0]]
    L = np.linalg.norm(d, axis=1)
    e = d / L[:, None]
    ee = np.einsum("bi,bj->bij", e, e)
    vertical = np.abs(e[:, 2]) > 1 - 1e-12
    N = np.where(vertical, -compression, 0.0)
    blocks = {"K": (E * A / L)[:, None, None] * ee,
              "KG": (N / L)[:, None, None] * (np.eye(3)[None] - ee),
              "M": (rho * A * L / 6.0)[:, None, None] * np.eye(3)[None]}
    n = 3 * idx.size
    dof = 3 * bars[:, :, None] + np.arange(3)[None, None, :]            # bars x 2 x 3
    mats = {}
    for name, B in blocks.items():
        sign = np.array([[1.0, -1.0], [-1.0, 1.0]]) if name != "M" else np.array([[2.0, 1.0], [1.0, 2.0]])
        Ke = np.einsum("ab,kij->kaibj", sign, B)                          # bars x 2 x 3 x 2 x 3
        rows = np.broadcast_to(dof[:, :, :, None, None], Ke.shape).ravel()
        cols = np.broadcast_to(dof[:, None, None, :, :], Ke.shape).ravel()
        mats[name] = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))
    grid = np.repeat(np.arange(1, idx.size + 1), 3)
    dofs = DofTable(grid, np.tile([1, 2, 3], idx.size), np.repeat(xyz, 3, axis=0))
    o, x1, y1 = 1, 1 + nx, 1 + ny * px
    cset = [(o, 1), (o, 2), (o, 3), (x1, 2), (x1, 3), (y1, 3)]
    model = Model(dofs, mats["M"], mats["K"], {"dead": mats["KG"]})
    return ErdCase("truss", model, ErdSettings((nx * h / 2, ny * h / 2, 0.0), (1, 2, 3, 4, 5, 6), cset))


def _truss(n_dof: int) -> ErdCase:
    n = max(2, round((n_dof / 3 / 2.0) ** (1 / 3)))          # cells nx = ny = n, nz = 2 n
    return truss_lattice(n, n, 2 * n)


def cylinder_shell(n_theta: int, n_z: int, *, radius: float = 1.0, length: float = 4.0, t: float = 0.004,
                   E: float = 7.0e10, nu: float = 0.3, rho: float = 2700.0, n_zz: float = -2.0e3) -> ErdCase:
    """A free-free cylinder (axis z, base at z = 0) of n_theta x n_z flat quads, axial membrane force n_zz."""
    from freefree.builders.shell import shell_mesh
    theta = 2 * np.pi * np.arange(n_theta) / n_theta
    z = np.linspace(0.0, length, n_z + 1)
    nodes = np.column_stack([np.tile(radius * np.cos(theta), n_z + 1), np.tile(radius * np.sin(theta), n_z + 1),
                             np.repeat(z, n_theta)])
    j, i = np.meshgrid(np.arange(n_z), np.arange(n_theta), indexing="ij")
    a = j * n_theta + i
    b = j * n_theta + (i + 1) % n_theta
    quads = np.column_stack([a.ravel(), b.ravel(), (b + n_theta).ravel(), (a + n_theta).ravel()])
    shell = shell_mesh(nodes, quads, E=E, nu=nu, t=t, rho=rho)
    KG = _membrane_axial_geometric_stiffness(nodes, quads, n_zz)
    cset = [(1, 1), (1, 2), (1, 3), (1 + n_theta // 2, 2), (1 + n_theta // 2, 3), (1 + n_theta // 4, 3)]
    model = Model(shell.dofs, shell.mass, shell.stiffness, {"dead": KG})
    return ErdCase("shell", model, ErdSettings((0.0, 0.0, 0.0), (1, 2, 3, 4, 5, 6), cset))


def _membrane_axial_geometric_stiffness(nodes, quads, n_zz) -> sp.csr_matrix:
    """N_zz int (dN_a/dz)(dN_b/dz) dA on the three translations (6 DOF per node), 2 x 2 Gauss on each quad
    (an axis-parallel rectangle in its own plane: z varies along its second side)."""
    g = np.array([-1.0, 1.0]) / np.sqrt(3.0)
    sx, se = np.array([-1.0, 1.0, 1.0, -1.0]), np.array([-1.0, -1.0, 1.0, 1.0])
    P = nodes[quads]                                                 # Q x 4 x 3
    S = np.zeros((len(quads), 4, 4))
    for xi in g:
        for eta in g:
            dxi, deta = 0.25 * sx * (1 + se * eta), 0.25 * se * (1 + sx * xi)
            x_xi, x_eta = np.einsum("a,qak->qk", dxi, P), np.einsum("a,qak->qk", deta, P)
            J = np.stack([np.einsum("qk,qk->q", x_xi, x_xi), np.einsum("qk,qk->q", x_xi, x_eta),
                          np.einsum("qk,qk->q", x_eta, x_eta)], 1)   # metric g11, g12, g22
            det = J[:, 0] * J[:, 2] - J[:, 1] ** 2
            inv = np.stack([J[:, 2], -J[:, 1], J[:, 0]], 1) / det[:, None]
            # gradient of N_a on the surface: (g^11 N_xi + g^12 N_eta) x_xi + (g^12 N_xi + g^22 N_eta) x_eta
            c1 = inv[:, 0, None] * dxi[None] + inv[:, 1, None] * deta[None]
            c2 = inv[:, 1, None] * dxi[None] + inv[:, 2, None] * deta[None]
            dNdz = c1 * x_xi[:, None, 2] + c2 * x_eta[:, None, 2]     # Q x 4
            S += np.sqrt(det)[:, None, None] * np.einsum("qa,qb->qab", dNdz, dNdz)
    S *= n_zz
    n = 6 * len(nodes)
    rows, cols, vals = [], [], []
    for c in range(3):
        dof = 6 * quads + c
        rows.append(np.broadcast_to(dof[:, :, None], S.shape).ravel())
        cols.append(np.broadcast_to(dof[:, None, :], S.shape).ravel())
        vals.append(S.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _shell(n_dof: int) -> ErdCase:
    n_theta = max(8, round((n_dof / 6 / 1.5) ** 0.5))
    return cylinder_shell(n_theta, max(2, round(1.5 * n_theta)))


def family_for_dofs(name: str, n_dof: int) -> ErdCase:
    return {"hex": _hex, "truss": _truss, "shell": _shell}[name](n_dof)
