"""The load stiffness of a follower pressure on faces: finite differences of the exact follower load, the
symmetry of a closed surface, and the rigid-body null space of a prestressed solid with follower end loads."""
import numpy as np
import pytest

from benchmarks.models import end_faces, hex_block
from freefree.builders.pressure import pressure_load_stiffness, pressure_loads, translation_dofs
from freefree.builders.shell import box_shell_mesh
from freefree.dofsets import DofTable
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError

_GAUSS = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def follower_load(xyz, faces, p):
    """f_a = -p int N_a (x_xi x x_eta) on the current (deformed) faces, 2 x 2 Gauss (exact here); p one value
    or one per face and Gauss point (F x 4, xi outer, eta inner), attached to the faces' material points."""
    f = np.zeros_like(xyz)
    sx, se = np.array([-1.0, 1.0, 1.0, -1.0]), np.array([-1.0, -1.0, 1.0, 1.0])
    for e, face in enumerate(faces):
        P = xyz[face]
        k = 0
        for xi in _GAUSS:
            for eta in _GAUSS:
                N = 0.25 * (1 + sx * xi) * (1 + se * eta)
                x_xi = (0.25 * sx * (1 + se * eta)) @ P
                x_eta = (0.25 * se * (1 + sx * xi)) @ P
                f[face] += -(p if np.ndim(p) == 0 else p[e][k]) * np.outer(N, np.cross(x_xi, x_eta))
                k += 1
    return f.ravel()


def load_derivative(xyz, faces, p, h=1e-6):
    """-d f / d x of the follower load by central differences."""
    fd = np.zeros((xyz.size, xyz.size))
    for j in range(xyz.size):
        e = np.zeros(xyz.size)
        e[j] = h
        fd[:, j] = -(follower_load(xyz + e.reshape(-1, 3), faces, p) -
                     follower_load(xyz - e.reshape(-1, 3), faces, p)) / (2 * h)
    return fd


def test_load_stiffness_is_minus_the_derivative_of_the_follower_load():
    rng = np.random.default_rng(3)
    xyz = np.array([[0, 0, 0], [1, 0, 0.1], [2, 0, 0], [0, 1, 0.2], [1, 1, 0], [2, 1, -0.1]], float)
    faces = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    p = 3.0e5
    Kc = pressure_load_stiffness(xyz, faces, p).toarray()
    np.testing.assert_allclose(Kc, load_derivative(xyz, faces, p), atol=1e-6 * np.abs(Kc).max())
    assert np.abs(Kc - Kc.T).max() > 0.1 * np.abs(Kc).max()        # an open surface: nonsymmetric
    u = rng.standard_normal(xyz.size) * 1e-7                         # and linear in the displacement
    np.testing.assert_allclose(follower_load(xyz + u.reshape(-1, 3), faces, p) - follower_load(xyz, faces, p),
                               -Kc @ u, rtol=1e-5, atol=1e-9 * np.abs(Kc @ u).max())


def test_closed_surface_is_symmetric():
    xyz = np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0], [0, 0, 3], [1, 0, 3], [1, 2, 3], [0, 2, 3.0]])
    faces = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    Kc = pressure_load_stiffness(xyz, faces, 2.0e5).toarray()
    np.testing.assert_allclose(Kc, Kc.T, atol=1e-10 * np.abs(Kc).max())


def test_follower_end_pressure_with_the_stress_stiffness_leaves_rigid_motions_free():
    """A block under axial compression sigma_zz = -p from pressures p on its end faces that follow the faces:
    the geometric stiffness of the stress and the end faces' load stiffness together do no work in a rigid
    motion, (K^g + K^cor) X = 0, while K^g alone has the pendulum term X' K^g X != 0."""
    s = hex_block(3, 2, 6, pressure=1.0e6)
    Kc = pressure_load_stiffness(s.xyz[::3], end_faces(s), 1.0e6)
    X = rigid_body_vectors(DofTable(s.grid, s.component, s.xyz), [0.5, 0.5, 2.0]).toarray()
    pendulum = np.abs(s.KG @ X).max()
    assert pendulum > 0.1 * abs(s.KG).max()
    assert np.abs((s.KG + Kc) @ X).max() < 1e-12 * pendulum
    assert np.abs((Kc - Kc.T)).max() > 0.1 * np.abs(Kc).max()


def test_pressure_loads_and_a_pressure_varying_over_the_faces():
    """pressure_loads is the follower load above, for one pressure, one per face and one per Gauss point; with
    a pressure varying over the faces K^cor is still minus the derivative of that load."""
    xyz = np.array([[0, 0, 0], [1, 0, 0.1], [2, 0, 0], [0, 1, 0.2], [1, 1, 0], [2, 1, -0.1]], float)
    faces = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    p_gp = np.array([[1.0, 2.0, 3.0, 4.0], [0.5, -1.0, 2.5, 1.5]]) * 1e5
    for p, p_ref in ((3.0e5, 3.0e5), ([1e5, 2e5], np.repeat([[1e5], [2e5]], 4, axis=1)), (p_gp, p_gp)):
        ref = follower_load(xyz, faces, p_ref)
        np.testing.assert_allclose(pressure_loads(xyz, faces, p), ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    Kc = pressure_load_stiffness(xyz, faces, p_gp).toarray()
    np.testing.assert_allclose(Kc, load_derivative(xyz, faces, p_gp), atol=1e-6 * np.abs(Kc).max())


def test_on_the_shell_quads_six_dof_per_node():
    """On a shell mesh (6 DOF per node, translations first) the loads and K^cor sit on the translations, equal
    to the 3-DOF ones there; on the closed box of shell quads K^cor is symmetric and the loads have no
    resultant and no moment."""
    nodes, quads = box_shell_mesh(0.2, 0.3, 0.25, np.linspace(-0.1, 0.1, 3), np.linspace(-0.15, 0.15, 4),
                                  np.linspace(0.0, 0.25, 3))
    n = len(nodes)
    tr = translation_dofs(n).ravel()
    K3 = pressure_load_stiffness(nodes, quads, -1.5e5).toarray()
    K6 = pressure_load_stiffness(nodes, quads, -1.5e5, n_dof=6 * n, dof_of_node=translation_dofs(n)).toarray()
    np.testing.assert_array_equal(K6[np.ix_(tr, tr)], K3)
    assert np.abs(K6).sum() == pytest.approx(np.abs(K3).sum(), rel=1e-14)        # nothing on the rotations
    np.testing.assert_allclose(K6, K6.T, atol=1e-12 * np.abs(K6).max())
    f = pressure_loads(nodes, quads, -1.5e5, n_dof=6 * n, dof_of_node=translation_dofs(n))
    np.testing.assert_array_equal(f[tr], pressure_loads(nodes, quads, -1.5e5))
    X = rigid_body_vectors(DofTable(np.repeat(np.arange(n), 6), np.tile(np.arange(1, 7), n),
                                    np.repeat(nodes, 6, axis=0)), [0.3, -0.1, 0.2]).toarray()
    assert np.abs(X.T @ f).max() < 1e-12 * np.abs(f).sum()
    # one open face of the box removed: nonsymmetric
    Ko = pressure_load_stiffness(nodes, quads[1:], -1.5e5).toarray()
    assert np.abs(Ko - Ko.T).max() > 0.1 * np.abs(Ko).max()


def test_bad_faces_are_refused():
    with pytest.raises(InputError, match="F x 4"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2]]), 1.0)
    with pytest.raises(InputError, match="outside the node list"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2, 9]]), 1.0)
    with pytest.raises(InputError, match="finite"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), np.nan)
    with pytest.raises(InputError, match="per face and Gauss point"):
        pressure_loads(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), np.ones((1, 3)))
    with pytest.raises(InputError, match="at least 3 DOF"):
        translation_dofs(4, 2)
