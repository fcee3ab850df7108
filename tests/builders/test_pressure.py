"""The load stiffness of a follower pressure on faces: finite differences of the exact follower load, the
symmetry of a closed surface, and the rigid-body null space of a prestressed solid with follower end loads."""
import numpy as np
import pytest

from benchmarks.models import end_faces, hex_block
from freefree.builders.pressure import pressure_load_stiffness
from freefree.dofsets import DofTable
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError

_GAUSS = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def follower_load(xyz, faces, p):
    """f_a = -p int N_a (x_xi x x_eta) on the current (deformed) faces, 2 x 2 Gauss (exact here)."""
    f = np.zeros_like(xyz)
    sx, se = np.array([-1.0, 1.0, 1.0, -1.0]), np.array([-1.0, -1.0, 1.0, 1.0])
    for face in faces:
        P = xyz[face]
        for xi in _GAUSS:
            for eta in _GAUSS:
                N = 0.25 * (1 + sx * xi) * (1 + se * eta)
                x_xi = (0.25 * sx * (1 + se * eta)) @ P
                x_eta = (0.25 * se * (1 + sx * xi)) @ P
                f[face] += -p * np.outer(N, np.cross(x_xi, x_eta))
    return f.ravel()


def test_load_stiffness_is_minus_the_derivative_of_the_follower_load():
    rng = np.random.default_rng(3)
    xyz = np.array([[0, 0, 0], [1, 0, 0.1], [2, 0, 0], [0, 1, 0.2], [1, 1, 0], [2, 1, -0.1]], float)
    faces = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    p = 3.0e5
    Kc = pressure_load_stiffness(xyz, faces, p).toarray()
    h = 1e-6
    fd = np.zeros_like(Kc)
    for j in range(xyz.size):
        e = np.zeros(xyz.size)
        e[j] = h
        fd[:, j] = -(follower_load(xyz + e.reshape(-1, 3), faces, p) -
                     follower_load(xyz - e.reshape(-1, 3), faces, p)) / (2 * h)
    np.testing.assert_allclose(Kc, fd, atol=1e-6 * np.abs(Kc).max())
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


def test_bad_faces_are_refused():
    with pytest.raises(InputError, match="F x 4"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2]]), 1.0)
    with pytest.raises(InputError, match="outside the node list"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2, 9]]), 1.0)
    with pytest.raises(InputError, match="finite"):
        pressure_load_stiffness(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), np.nan)
