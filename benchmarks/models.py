"""Fast generator of 3D sparse free-free solid models for benchmarks.

A rectangular block ``[0, Lx] x [0, Ly] x [0, Lz]`` is meshed with a uniform
grid of trilinear 8-node hexahedra (isotropic linear elasticity, 3
translational DOF per node).  Three matrices are built:

* ``K``  - elastic stiffness (full 2x2x2 Gauss integration, exact for the box),
* ``M``  - consistent mass (exact with 2x2x2 Gauss for trilinear shapes),
* ``KG`` - dead-load geometric stiffness of the Green-Lagrange strain for a
  uniform initial stress ``S_zz = -pressure`` (axial compression along z):
  ``KG_e = S_zz * int_V (dN/dz)(dN/dz)^T dV  (x)  I_3``.  With this sign
  convention ``KG`` is negative semidefinite under compression and the
  loaded stiffness is ``K + KG``.

Assembly
--------
The mesh is uniform, so every element has the same 24x24 matrices; they are
computed once.  Instead of building a COO triplet list (576 entries per
element, ~2.4x nnz) and letting scipy sort and sum it, the CSR arrays are
written directly from a 27-point node stencil: for every node and each of
its 27 neighbour offsets the value is the sum of the element-matrix blocks of
the (up to 8) elements the two nodes share.  This is the same sum a COO->CSR
scatter computes, done as 64 vectorised slice additions (one per pair of
element corners), and the column indices come out sorted because the
offsets are enumerated in node-number order.  Working memory is a small
multiple of nnz; indices are int32 whenever nnz < 2**31.

Because ``Ke`` is exactly symmetric and every (i, j) / (j, i) entry pair is
accumulated over the same elements in the same order, ``K`` (and ``M``,
``KG``) are bitwise symmetric.

``M`` and ``KG`` are block-identity in the components (no coupling between
x, y and z), so they are stored without the structurally zero off-component
entries: their nnz is one third of ``K``'s.

DOF order is node-major (node 1 components 1,2,3, node 2, ...); node ids
start at 1 and are numbered x fastest, then y, then z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.sparse as sp

__all__ = [
    "SolidModel",
    "end_faces",
    "hex_block",
    "hex_block_for_dofs",
    "hex8_element_matrices",
]


@dataclass
class SolidModel:
    grid: np.ndarray  # (N,) int64 grid id of each DOF, node ids start at 1
    component: np.ndarray  # (N,) int64 in {1,2,3}
    xyz: np.ndarray  # (N,3) coordinates of each DOF's node
    K: sp.csr_matrix  # elastic stiffness, symmetric
    M: sp.csr_matrix  # consistent mass
    KG: sp.csr_matrix  # dead-load geometric stiffness for sigma_zz = -pressure
    cset: list[tuple[int, int]]  # statically determinate 3-2-1 support on z=0
    shape: tuple[int, int, int]  # elements nx, ny, nz


# Local corner a = i + 2 j + 4 k of the unit cell, (i, j, k) in {0, 1}^3:
# the same "x fastest" ordering as the global node numbering.
_CORNERS = np.array([(i, j, k) for k in (0, 1) for j in (0, 1) for i in (0, 1)], dtype=np.int64)


def _hex8_scalar_parts(h):
    """Gauss-point shape functions and physical gradients of a box hex8.

    Returns ``N`` (8 gp, 8 nodes), ``dN`` (8 gp, 3, 8 nodes), ``w`` (8,) with
    the Jacobian determinant folded into the weights.
    """
    hx, hy, hz = (float(v) for v in h)
    g = 1.0 / np.sqrt(3.0)
    gp = np.array([(a, b, c) for c in (-g, g) for b in (-g, g) for a in (-g, g)])
    sgn = 2.0 * _CORNERS - 1.0  # (8 nodes, 3) natural coordinates of the corners
    # 1-D linear factors per gp, node, axis: (1 + s_a * xi) / 2
    f = 0.5 * (1.0 + gp[:, None, :] * sgn[None, :, :])  # (gp, node, 3)
    df = 0.5 * sgn[None, :, :] * np.ones((8, 1, 1))  # d/dxi of the factors
    N = f[..., 0] * f[..., 1] * f[..., 2]
    jac = np.array([2.0 / hx, 2.0 / hy, 2.0 / hz])  # dxi/dx (diagonal Jacobian)
    dN = np.empty((8, 3, 8))
    dN[:, 0, :] = df[..., 0] * f[..., 1] * f[..., 2] * jac[0]
    dN[:, 1, :] = f[..., 0] * df[..., 1] * f[..., 2] * jac[1]
    dN[:, 2, :] = f[..., 0] * f[..., 1] * df[..., 2] * jac[2]
    w = np.full(8, hx * hy * hz / 8.0)  # unit Gauss weights times det J
    return N, dN, w


def _isotropic_D(E, nu):
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[np.arange(3), np.arange(3)] += 2.0 * mu
    D[np.arange(3, 6), np.arange(3, 6)] = mu
    return D


def _hex8_parts(h, E, nu, rho):
    """Element stiffness (24x24) and the 8x8 scalar mass / dN/dz Gram blocks."""
    N, dN, w = _hex8_scalar_parts(h)
    # Strain-displacement B (gp, 6, 24); strains (xx, yy, zz, yz, xz, xy), engineering shear.
    B = np.zeros((8, 6, 24))
    dx, dy, dz = dN[:, 0, :], dN[:, 1, :], dN[:, 2, :]
    B[:, 0, 0::3] = dx
    B[:, 1, 1::3] = dy
    B[:, 2, 2::3] = dz
    B[:, 3, 1::3] = dz
    B[:, 3, 2::3] = dy
    B[:, 4, 0::3] = dz
    B[:, 4, 2::3] = dx
    B[:, 5, 0::3] = dy
    B[:, 5, 1::3] = dx
    D = _isotropic_D(E, nu)
    Ke = np.einsum("g,gia,ij,gjb->ab", w, B, D, B)
    Ms = rho * np.einsum("g,ga,gb->ab", w, N, N)
    Gs = np.einsum("g,ga,gb->ab", w, dz, dz)
    # Exact symmetry (bitwise) so that the assembled matrices are bitwise symmetric.
    Ke = 0.5 * (Ke + Ke.T)
    Ms = 0.5 * (Ms + Ms.T)
    Gs = 0.5 * (Gs + Gs.T)
    return Ke, Ms, Gs


def hex8_element_matrices(h, *, E=7.0e10, nu=0.3, rho=2700.0, szz=-1.0e6):
    """The 24x24 ``Ke, Me, KGe`` of a box hex8 with edge lengths ``h = (hx, hy, hz)``.

    Element DOF order: local node ``a = i + 2j + 4k`` (corner ``(i, j, k)`` of
    the box, x fastest), components x, y, z: DOF ``3a + c``.
    ``KGe = szz * int (dN/dz)(dN/dz)^T dV (x) I_3``.
    """
    Ke, Ms, Gs = _hex8_parts(h, E, nu, rho)
    eye = np.eye(3)
    return Ke, np.kron(Ms, eye), np.kron(szz * Gs, eye)


def _index_dtype(nnz, n):
    return np.int32 if max(nnz, n) < np.iinfo(np.int32).max else np.int64


def hex_block(
    nx,
    ny,
    nz,
    *,
    size=(1.0, 1.0, 4.0),
    E=7.0e10,
    nu=0.3,
    rho=2700.0,
    pressure=1.0e6,
) -> SolidModel:
    """Free-free block ``size`` meshed with ``nx * ny * nz`` trilinear hexahedra."""
    nx, ny, nz = int(nx), int(ny), int(nz)
    if min(nx, ny, nz) < 1:
        raise ValueError(f"need at least one element per direction, got {(nx, ny, nz)}")
    Lx, Ly, Lz = (float(v) for v in size)
    if min(Lx, Ly, Lz) <= 0.0:
        raise ValueError(f"size must be positive, got {size}")
    h = (Lx / nx, Ly / ny, Lz / nz)
    Ke, Ms, Gs = _hex8_parts(h, E, nu, rho)
    KGs = -float(pressure) * Gs

    px, py, pz = nx + 1, ny + 1, nz + 1
    nnode = px * py * pz
    ndof = 3 * nnode
    sy, sz = px, px * py  # node-id strides

    # Offsets o = (dx+1) + 3 (dy+1) + 9 (dz+1): increasing neighbour node id.
    offs = np.array([(i, j, k) for k in (-1, 0, 1) for j in (-1, 0, 1) for i in (-1, 0, 1)])

    # Stencil values: V[z, y, x, rc, o, cc] (K) and S[z, y, x, o, m] (m=0: M, m=1: KG).
    V = np.zeros((pz, py, px, 3, 27, 3))
    S = np.zeros((pz, py, px, 27, 2))
    scal = np.stack([Ms, KGs], axis=-1)  # (8, 8, 2)
    for a, (i, j, k) in enumerate(_CORNERS):  # ascending a: same order for (i,j) and (j,i)
        # nodes that are local corner a of element (x - i, y - j, z - k)
        reg = (slice(k, k + nz), slice(j, j + ny), slice(i, i + nx))
        Vr = V[reg]
        Sr = S[reg]
        for b, (ib, jb, kb) in enumerate(_CORNERS):
            o = (ib - i + 1) + 3 * (jb - j + 1) + 9 * (kb - k + 1)
            Vr[:, :, :, :, o, :] += Ke[3 * a : 3 * a + 3, 3 * b : 3 * b + 3]
            Sr[:, :, :, o, :] += scal[a, b]

    # Which neighbour offsets fall inside the grid, per node: (nnode, 27).
    def _ok(n):
        c = np.arange(n)[:, None] + np.array([-1, 0, 1])[None, :]
        return (c >= 0) & (c < n)

    vx, vy, vz = _ok(px), _ok(py), _ok(pz)
    valid = (
        vz[:, None, None, :, None, None]
        & vy[None, :, None, None, :, None]
        & vx[None, None, :, None, None, :]
    ).reshape(nnode, 27)
    count = valid.sum(axis=1)  # neighbours per node (8..27)

    nnz_k = 9 * int(count.sum())
    nnz_s = 3 * int(count.sum())
    idt = _index_dtype(nnz_k, ndof)

    delta = (offs[:, 0] + sy * offs[:, 1] + sz * offs[:, 2]).astype(idt)
    col3 = 3 * (np.arange(nnode, dtype=idt)[:, None] + delta[None, :])  # (nnode, 27), garbage where invalid
    comp = np.arange(3, dtype=idt)

    # --- K: rows (node, rc), entries (o, cc) ---
    mask_k = np.broadcast_to(valid[:, None, :, None], (nnode, 3, 27, 3))
    k_data = V.reshape(nnode, 3, 27, 3)[mask_k]
    del V
    k_ind = np.broadcast_to(col3[:, None, :, None] + comp, (nnode, 3, 27, 3))[mask_k]
    del mask_k
    k_ptr = np.zeros(ndof + 1, dtype=idt)
    np.cumsum(np.repeat(3 * count, 3), out=k_ptr[1:])
    K = sp.csr_matrix((k_data, k_ind, k_ptr), shape=(ndof, ndof), copy=False)
    del k_data, k_ind

    # --- M and KG: block identity, rows (node, c), entries (o) in component c ---
    mask_s = np.broadcast_to(valid[:, None, :], (nnode, 3, 27))
    s_ind = np.broadcast_to(col3[:, None, :] + comp[None, :, None], (nnode, 3, 27))[mask_s]
    s_ptr = np.zeros(ndof + 1, dtype=idt)
    np.cumsum(np.repeat(count, 3), out=s_ptr[1:])
    S = S.reshape(nnode, 27, 2)
    m_data = np.broadcast_to(S[:, None, :, 0], (nnode, 3, 27))[mask_s]
    g_data = np.broadcast_to(S[:, None, :, 1], (nnode, 3, 27))[mask_s]
    del S, mask_s, col3
    M = sp.csr_matrix((m_data, s_ind, s_ptr), shape=(ndof, ndof), copy=False)
    KG = sp.csr_matrix((g_data, s_ind.copy(), s_ptr.copy()), shape=(ndof, ndof), copy=False)
    for A in (K, M, KG):
        A.has_sorted_indices = True
        A.has_canonical_format = True
    assert K.nnz == nnz_k and M.nnz == nnz_s and KG.nnz == nnz_s

    # --- DOF tables ---
    node_ids = np.arange(1, nnode + 1, dtype=np.int64)
    iz, iy, ix = np.unravel_index(np.arange(nnode), (pz, py, px))
    node_xyz = np.column_stack([ix * h[0], iy * h[1], iz * h[2]])
    node_xyz[ix == nx, 0] = Lx  # exact faces (no round-off from i * h)
    node_xyz[iy == ny, 1] = Ly
    node_xyz[iz == nz, 2] = Lz
    grid = np.repeat(node_ids, 3)
    component = np.tile(np.array([1, 2, 3], dtype=np.int64), nnode)
    xyz = np.repeat(node_xyz, 3, axis=0)

    # 3-2-1 support on z = 0: (0,0,0) xyz; (Lx,0,0) y,z; (0,Ly,0) z.
    n_origin = 1
    n_xaxis = 1 + nx
    n_yaxis = 1 + ny * px
    cset = [
        (n_origin, 1),
        (n_origin, 2),
        (n_origin, 3),
        (n_xaxis, 2),
        (n_xaxis, 3),
        (n_yaxis, 3),
    ]
    return SolidModel(
        grid=grid,
        component=component,
        xyz=xyz,
        K=K,
        M=M,
        KG=KG,
        cset=cset,
        shape=(nx, ny, nz),
    )


def _shape_for_dofs(n_dof, aspect):
    a = np.asarray(aspect, dtype=float)
    if a.shape != (3,) or np.any(a <= 0):
        raise ValueError(f"aspect must be three positive numbers, got {aspect}")
    target = float(n_dof) / 3.0
    if target < 8:
        raise ValueError(f"n_dof={n_dof} is below the smallest mesh (24 DOF)")

    def nodes(t):
        return np.prod(a * t + 1.0) - target

    t = scipy.optimize.brentq(nodes, 0.0, target)
    return tuple(max(1, int(round(v))) for v in a * t)


def hex_block_for_dofs(n_dof: int, *, aspect=(1, 1, 4), **kw) -> SolidModel:
    """Block with about ``n_dof`` DOF and element counts in the ratio ``aspect``.

    If ``size`` is not given it is taken proportional to ``aspect`` with
    ``Lx = 1`` (cubic elements; for the default aspect this is the
    ``hex_block`` default size ``(1, 1, 4)``).
    """
    nx, ny, nz = _shape_for_dofs(n_dof, aspect)
    if "size" not in kw:
        a = np.asarray(aspect, dtype=float)
        kw["size"] = tuple(float(v) for v in a / a[0])
    return hex_block(nx, ny, nz, **kw)


def _matrix_mb(A):
    return (A.data.nbytes + A.indices.nbytes + A.indptr.nbytes) / 2**20


if __name__ == "__main__":
    import resource
    import time

    print(f"{'target':>8} {'shape':>16} {'N':>8} {'nnz(K)':>11} {'nnz(M)':>10} "
          f"{'nnz(KG)':>10} {'MB(K+M+KG)':>11} {'build s':>8} {'peak RSS MB':>12}")
    for target in (20_000, 100_000, 300_000):
        t0 = time.perf_counter()
        m = hex_block_for_dofs(target)
        dt = time.perf_counter() - t0
        mb = _matrix_mb(m.K) + _matrix_mb(m.M) + _matrix_mb(m.KG)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        print(f"{target:>8} {str(m.shape):>16} {m.K.shape[0]:>8} {m.K.nnz:>11} {m.M.nnz:>10} "
              f"{m.KG.nnz:>10} {mb:>11.1f} {dt:>8.2f} {rss:>12.0f}")
        del m


def end_faces(solid: SolidModel) -> np.ndarray:
    """The element faces on z = 0 and z = Lz as node-index quads (0-based, into the node list
    ``solid.xyz[::3]``), counter-clockwise seen from outside: where end pressures act."""
    nx, ny, nz = solid.shape
    px, py = nx + 1, ny + 1
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    i, j = i.ravel(), j.ravel()

    def quads(k):
        base = i + px * (j + py * k)
        return np.column_stack([base, base + 1, base + 1 + px, base + px])

    return np.vstack([quads(nz), quads(0)[:, ::-1]])
