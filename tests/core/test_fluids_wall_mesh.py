"""Coupling (3): a liquid whose tank walls are the wet nodes of a structural mesh (issue 5)."""
import numpy as np
import pytest

from freefree import fluids as F
from freefree.dofsets import DofTable
from freefree.errors import InputError
from freefree.fluids.wall_mesh import _wall_gravity_hessian
from freefree.quad import bilinear_shapes

A, B, HEIGHT, FILL, RHO, G = 0.2, 0.3, 0.3, 0.2, 1000.0, 9.81
POS = np.array([0.05, -0.02, 0.1])
N = 6


def wall_grid_points(a=A, b=B, fill=FILL, n=N, pos=POS, skip=None):
    """Points of a structural box-wall mesh on the liquid mesh's lines (bottom and sides to the fill)."""
    x, y, z = F.box_mesh_lines(a, b, fill, n)
    pts = {(xi, yi, 0.0) for xi in x for yi in y}
    for zi in z:
        pts |= {(xi, s * b / 2, zi) for xi in x for s in (-1, 1)} | {(s * a / 2, yi, zi) for yi in y for s in (-1, 1)}
    pts = np.array(sorted(pts)) + pos
    if skip is not None:
        pts = np.delete(pts, skip, axis=0)
    return pts


def shell_dofs(pts):
    ng = len(pts)
    return DofTable(np.repeat(np.arange(1, ng + 1), 6), np.tile(np.arange(1, 7), ng), np.repeat(pts, 6, axis=0))


@pytest.fixture(scope="module")
def liquids():
    dofs = shell_dofs(wall_grid_points())
    mesh = F.wall_mesh_liquid((A, B, HEIGHT), FILL, RHO, G, dofs, position=POS, n=N, first_grid=100000)
    rigid = F.rigid_tank_liquid("box", (A, B, HEIGHT), FILL, RHO, G, position=POS, n=N, grid=1, first_grid=100000)
    return mesh, rigid


def test_a_rigidly_moving_wall_mesh_reproduces_the_rigid_tank(liquids):
    """Tie every wet grid to one grid rigidly (u = t + theta x r): the added mass and the free-surface blocks
    equal coupling (1)'s exactly; the wall block differs only by the second-order rotation term, which is the
    ERD-form correction K_rot(c.g. - p0) - X'KX the model delivers."""
    mesh, rigid = liquids
    nw = 3 * mesh.wet_grids.size
    T = np.zeros((nw + mesh.dofs.size, 6 + rigid.dofs.size))
    T[:nw, :6] = F.rigid_columns(mesh.wet_xyz, rigid.grid_position).reshape(-1, 6)
    T[nw:, 6:] = np.eye(rigid.dofs.size)
    assert np.array_equal(mesh.dofs.grid, rigid.dofs.grid)
    M3, K3 = T.T @ mesh.mass @ T, T.T @ mesh.stiffness @ T
    np.testing.assert_allclose(M3, rigid.mass, atol=1e-12 * np.abs(rigid.mass).max())
    D = K3 - rigid.stiffness
    assert np.abs(D[6:]).max() < 1e-12 * np.abs(rigid.stiffness).max()
    np.testing.assert_allclose(D[:6, :6], -mesh.erd_stiffness_rr(rigid.grid_position), atol=1e-10)
    # the correction is the work of the hydrostatic pressure on the second-order part of a rotation:
    # nonzero, rotations only
    dk = mesh.erd_stiffness_rr(rigid.grid_position)
    assert np.abs(dk[:3]).max() < 1e-10 and np.abs(dk[3:, 3:]).max() > 1.0


def test_alpha_is_minus_m_g_h_about_any_erd_point(liquids):
    mesh, _ = liquids
    m = RHO * A * B * FILL
    for p0 in (POS, POS + [0.0, 0.0, -0.7], POS + [0.1, 0.05, 0.3]):
        X = mesh._rigid(p0)
        K_rr = X.T @ mesh.stiffness @ X + mesh.erd_stiffness_rr(p0)
        h = mesh.cg[2] - p0[2]
        np.testing.assert_allclose([K_rr[3, 3], K_rr[4, 4]], -m * G * h, rtol=1e-9)
    assert mesh.liquid_mass == pytest.approx(m, rel=1e-12)


def exact_wall_potential(nodes, faces, U, z0, n_gauss=5):
    """int ((z - z0)^2 / 2) n_z dA over the displaced bilinear faces, by Gauss quadrature (exact)."""
    g, w = np.polynomial.legendre.leggauss(n_gauss)
    P = nodes[faces] + U.reshape(-1, 3)[faces]
    total = 0.0
    for a, wa in zip(g, w):
        for b, wb in zip(g, w):
            Nq, Na, Nb = bilinear_shapes(a, b)
            x = np.einsum("i,fik->fk", Nq, P)
            n = np.cross(np.einsum("i,fik->fk", Na, P), np.einsum("i,fik->fk", Nb, P))
            total += wa * wb * np.sum(0.5 * (x[:, 2] - z0) ** 2 * n[:, 2])
    return total


def test_wall_gravity_hessian_equals_finite_differences_of_the_exact_potential():
    """Second differences of the exact potential of displaced faces (random, tilted and vertical faces)
    against v' H v and the polarised mixed terms u' H v."""
    rng = np.random.default_rng(3)
    nodes = rng.uniform(-0.5, 0.5, (9, 3))
    nodes[:, 2] -= 0.8
    faces = np.array([[0, 1, 2, 3], [3, 2, 4, 5], [5, 6, 7, 8], [1, 0, 6, 5]])
    z0 = 0.0
    H = _wall_gravity_hessian(nodes, faces, z0).toarray()
    f = lambda U: exact_wall_potential(nodes, faces, U, z0)     # noqa: E731
    eps = 1e-4
    for _ in range(4):
        u, v = rng.standard_normal(27), rng.standard_normal(27)
        d2 = (f(eps * v) - 2 * f(0 * v) + f(-eps * v)) / eps ** 2
        assert d2 == pytest.approx(v @ H @ v, rel=1e-6, abs=1e-9)
        mixed = (f(eps * (u + v)) - f(eps * (u - v)) - f(eps * (v - u)) + f(-eps * (u + v))) / (4 * eps ** 2)
        assert mixed == pytest.approx(u @ H @ v, rel=1e-6, abs=1e-9)


def test_a_wet_mesh_that_does_not_close_the_volume_is_named():
    dofs = shell_dofs(wall_grid_points(skip=[7]))
    missing = wall_grid_points()[7]
    with pytest.raises(InputError, match=r"does not close the liquid's volume: no structural grid at \["
                       + f"{round(missing[0], 9)}"):
        F.wall_mesh_liquid((A, B, HEIGHT), FILL, RHO, G, dofs, position=POS, n=N)
    pts = wall_grid_points()
    no_trans = DofTable(np.arange(1, len(pts) + 1), np.full(len(pts), 4), pts)
    with pytest.raises(InputError, match="translations 1, 2, 3"):
        F.wall_mesh_liquid((A, B, HEIGHT), FILL, RHO, G, no_trans, position=POS, n=N)
    with pytest.raises(InputError, match="fill_height 0.5 is above the tank"):
        F.wall_mesh_liquid((A, B, HEIGHT), 0.5, RHO, G, dofs, position=POS, n=N)


def test_the_wall_load_is_the_hydrostatic_pressure(liquids):
    """f = grad V on the wet nodes: its resultant is the liquid's weight upward (the bottom's pressure
    rho g h A; the side walls cancel) and its moment about the c.g. vanishes."""
    mesh, _ = liquids
    f = mesh.wall_load.reshape(-1, 3)
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0, mesh.liquid_mass * G], atol=1e-9 * mesh.liquid_mass * G)
    moment = np.cross(mesh.wet_xyz - mesh.cg, f).sum(axis=0)
    assert np.abs(moment).max() < 1e-9 * mesh.liquid_mass * G


def test_a_rigid_cylinder_wall_mesh_reproduces_the_rigid_cylinder_tank():
    """Coupling (3) on an upright cylinder (grids at liquid_wall_points, the axis's collapsed faces included):
    rigidly tied, the same added mass and free-surface stiffness as coupling (1), and alpha = -m g h."""
    dims, fill, pos = (0.1, 0.3), 0.15, np.array([0.02, 0.0, -0.1])
    pts = F.liquid_wall_points("cylinder", dims, fill, n=4, position=pos)
    mesh = F.wall_mesh_liquid(dims, fill, RHO, G, shell_dofs(pts), position=pos, n=4, first_grid=100000,
                              shape="cylinder")
    rigid = F.rigid_tank_liquid("cylinder", dims, fill, RHO, G, position=pos, n=4, grid=1, first_grid=100000)
    nw = 3 * mesh.wet_grids.size
    T = np.zeros((nw + mesh.dofs.size, 6 + rigid.dofs.size))
    T[:nw, :6] = F.rigid_columns(mesh.wet_xyz, rigid.grid_position).reshape(-1, 6)
    T[nw:, 6:] = np.eye(rigid.dofs.size)
    np.testing.assert_allclose(T.T @ mesh.mass @ T, rigid.mass, atol=1e-12 * np.abs(rigid.mass).max())
    D = T.T @ mesh.stiffness @ T - rigid.stiffness
    assert np.abs(D[6:]).max() < 1e-12 * np.abs(rigid.stiffness).max()
    X = mesh._rigid(pos)
    K_rr = X.T @ mesh.stiffness @ X + mesh.erd_stiffness_rr(pos)
    np.testing.assert_allclose([K_rr[3, 3], K_rr[4, 4]], -mesh.liquid_mass * G * fill / 2, rtol=1e-9)
