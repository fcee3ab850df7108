"""The shell quads' membrane-prestress geometric stiffness against closed forms (plate buckling, a tensioned
membrane), the work of the initial stresses in rigid rotations, the free-free static solve, and the follower
pressure's (K^g + K^cor) X on closed and open shells."""
import numpy as np
import pytest
import scipy.linalg as la

from freefree.builders.shell import box_shell_mesh, local_frame, plate_mesh
from freefree.builders.shell_kg import (ShellMesh, free_free_static, isostatic_support, membrane_resultants,
                                        self_equilibrated, shell_geometric_stiffness, static_resultants)
from freefree.builders.tank_wall import (cylinder_wall, internal_pressure_load_stiffness,
                                         internal_pressure_loads)
from freefree.dofsets import DofTable
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError
from freefree.quad import bilinear_shapes

E, NU, RHO = 7.0e10, 0.3, 2700.0
G2 = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def plate(a, b, nx, ny, t):
    return ShellMesh(*plate_mesh(a, b, nx, ny), E=E, nu=NU, t=t, rho=RHO)


def simply_supported_plate_rows(mesh, a, b):
    """Kept rows of a plate problem: w = 0 on the edges; u, v and the drilling rotation held everywhere."""
    nd, n = mesh.nodes, len(mesh.nodes)
    edge = np.flatnonzero((nd[:, 0] < 1e-12) | (nd[:, 0] > a - 1e-12) | (nd[:, 1] < 1e-12) | (nd[:, 1] > b - 1e-12))
    fixed = np.concatenate([edge * 6 + 2, np.arange(n) * 6, np.arange(n) * 6 + 1, np.arange(n) * 6 + 5])
    return np.setdiff1d(np.arange(6 * n), fixed)


def rigid(mesh, point):
    n = len(mesh.nodes)
    return rigid_body_vectors(DofTable(np.repeat(np.arange(n), 6), np.tile(np.arange(1, 7), n),
                                       np.repeat(mesh.nodes, 6, axis=0)), point).toarray()


def membrane_nodal_forces(mesh, N):
    """Reference: f_a = sum_e int N_a,alpha N_alpha,beta e_beta dA (basic frame), N per quad and Gauss point
    (F x 4 x 3), by a plain loop over the quads on shell.local_frame and quad.bilinear_shapes."""
    f = np.zeros((len(mesh.nodes), 3))
    for e, q in enumerate(mesh.quads):
        P = mesh.nodes[q]
        lam = local_frame(P)
        xy = (P - P.mean(axis=0)) @ lam[:2].T
        k = 0
        for a in G2:
            for b in G2:
                _, Na, Nb = bilinear_shapes(a, b)
                J = np.array([Na @ xy, Nb @ xy])
                grad = np.linalg.solve(J, np.vstack([Na, Nb]))          # 2 x 4
                Nxx, Nyy, Nxy = N[e, k]
                S = np.array([[Nxx, Nxy], [Nxy, Nyy]])
                f[q] += np.linalg.det(J) * (grad.T @ S @ lam[:2])
                k += 1
    return f


def tilted_patch():
    """Six flat quads of a faceted cylinder (radius 0.7) tilted off the axes: curved, skewed to the frame."""
    wall = cylinder_wall(0.7, [0.0, 0.4, 0.9], 9, E=E, nu=NU, t=0.002, rho=RHO)
    keep = np.flatnonzero(np.isin(np.arange(len(wall.quads)) % 9, [0, 1, 2]))
    quads = wall.quads[keep]
    used, inverse = np.unique(quads, return_inverse=True)
    rot = la.expm(np.array([[0, -0.3, 0.5], [0.3, 0, -0.2], [-0.5, 0.2, 0]]))
    return ShellMesh(wall.nodes[used] @ rot.T + [0.1, -0.2, 0.3], inverse.reshape(-1, 4), E=E, nu=NU, t=0.002,
                     rho=RHO)


def test_simply_supported_square_plate_buckles_at_the_classical_load():
    """Uniform compression N_xx = -N: N_cr = 4 pi^2 D / b^2 (k = 4, square plate); the mesh error falls as h^2."""
    a = b = 1.0
    t = 0.005
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    exact = 4 * np.pi ** 2 * D / b ** 2
    errors = []
    for nel in (4, 8, 16):
        mesh = plate(a, b, nel, nel, t)
        keep = simply_supported_plate_rows(mesh, a, b)
        K = mesh.model().stiffness[keep][:, keep].toarray()
        KG = shell_geometric_stiffness(mesh, [-1.0, 0.0, 0.0])[keep][:, keep].toarray()
        mu = la.eigh(-KG, K, eigvals_only=True, subset_by_index=[len(keep) - 1, len(keep) - 1])[0]
        errors.append(1.0 / mu / exact - 1)
    # measured: +9.27 %, +2.16 %, +0.49 % (converging from above, as the displacement method should)
    assert 0 < errors[2] < 0.006 and 0 < errors[1] < 0.025
    assert 3.5 < errors[0] / errors[1] < 5.0 and 3.5 < errors[1] / errors[2] < 5.0


def test_tensioned_membrane_frequency_is_the_closed_form():
    """N_xx = N_yy = T on a 1 x 0.8 m membrane held on its edges: omega = pi c sqrt(1/a^2 + 1/b^2),
    c = sqrt(T / (rho t)); the bending stiffness adds 8e-6 of it here (t = 0.1 mm, T = 10 kN/m)."""
    a, b, t, T = 1.0, 0.8, 1e-4, 1e4
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    assert D * np.pi ** 2 * (1 / a ** 2 + 1 / b ** 2) / T < 2e-5
    exact = np.pi * np.sqrt(T / (RHO * t)) * np.sqrt(1 / a ** 2 + 1 / b ** 2)
    errors = []
    for nel in (4, 8, 16):
        mesh = plate(a, b, nel, nel, t)
        model = mesh.model()
        keep = simply_supported_plate_rows(mesh, a, b)
        K = (model.stiffness + shell_geometric_stiffness(mesh, [T, T, 0.0]))[keep][:, keep].toarray()
        lam = la.eigh(K, model.mass[keep][:, keep].toarray(), eigvals_only=True, subset_by_index=[0, 0])[0]
        errors.append(np.sqrt(lam) / exact - 1)
    # measured: +2.59 %, +0.645 %, +0.162 %
    assert 0 < errors[2] < 0.002
    assert 3.8 < errors[0] / errors[1] < 4.2 and 3.8 < errors[1] / errors[2] < 4.2


def test_kg_is_symmetric_linear_in_n_and_free_of_rigid_translations():
    mesh = tilted_patch()
    rng = np.random.default_rng(7)
    N1 = rng.standard_normal((len(mesh.quads), 4, 3)) * 1e3
    N2 = rng.standard_normal((len(mesh.quads), 3)) * 1e3
    K1 = shell_geometric_stiffness(mesh, N1).toarray()
    K2 = shell_geometric_stiffness(mesh, N2).toarray()
    scale = np.abs(K1).max()
    np.testing.assert_allclose(K1, K1.T, atol=1e-13 * scale)
    assert shell_geometric_stiffness(mesh, np.zeros(3)).nnz == 0
    np.testing.assert_allclose(shell_geometric_stiffness(mesh, 2.5 * N1 - 0.5 * N2[:, None, :]).toarray(),
                               2.5 * K1 - 0.5 * K2, atol=1e-12 * scale)
    X = rigid(mesh, (0.3, 0.1, -0.2))
    assert np.abs(K1 @ X[:, :3]).max() < 1e-12 * scale
    rot = np.arange(mesh.n_dof).reshape(-1, 6)[:, 3:].ravel()
    assert not K1[rot].any() and not K1[:, rot].any()              # nothing on the rotations


def test_a_rigid_rotation_does_the_work_of_the_initial_stresses():
    """Energy: X_theta' K^g X_theta = sum_e A_e [theta^2 tr N - (P theta)' N (P theta)] (P theta: theta's
    components on e1, e2), the second-order strain 1/2 u_,a . u_,b of u = theta x r. Forces: K^g X_theta =
    theta x f^m at each node, the membrane nodal forces rotated with the shell."""
    mesh = tilted_patch()
    rng = np.random.default_rng(11)
    N = rng.standard_normal((len(mesh.quads), 3)) * 1e3                     # constant per quad
    KG = shell_geometric_stiffness(mesh, N)
    X = rigid(mesh, (0.3, 0.1, -0.2))
    for j in (3, 4, 5):
        theta = np.eye(3)[j - 3]
        work = 0.0
        for e, q in enumerate(mesh.quads):
            P = mesh.nodes[q]
            lam = local_frame(P)
            area = 0.5 * np.linalg.norm(np.cross(P[2] - P[0], P[3] - P[1]))
            S = np.array([[N[e, 0], N[e, 2]], [N[e, 2], N[e, 1]]])
            pt = lam[:2] @ theta
            work += area * (theta @ theta * np.trace(S) - pt @ S @ pt)
        assert X[:, j] @ KG @ X[:, j] == pytest.approx(work, rel=1e-12)
        fm = membrane_nodal_forces(mesh, np.broadcast_to(N[:, None, :], (len(N), 4, 3)))
        forces = (KG @ X[:, j]).reshape(-1, 6)
        np.testing.assert_allclose(forces[:, :3], np.cross(theta, fm), atol=1e-12 * np.abs(fm).max())
        assert not forces[:, 3:].any()


def test_membrane_resultants_of_a_uniform_strain_are_exact():
    """A uniform in-plane strain of a plate gives N = D_m eps at every Gauss point."""
    mesh = plate(1.0, 0.5, 3, 2, 0.003)
    exx, eyy, gxy = 2e-4, -1e-4, 3e-4
    u = np.zeros(mesh.n_dof)
    u[0::6] = exx * mesh.nodes[:, 0] + gxy * mesh.nodes[:, 1]
    u[1::6] = eyy * mesh.nodes[:, 1]
    N = membrane_resultants(mesh, u)
    c = E * 0.003 / (1 - NU ** 2)
    np.testing.assert_allclose(N, np.broadcast_to([c * (exx + NU * eyy), c * (eyy + NU * exx),
                                                    c * (1 - NU) / 2 * gxy], N.shape), rtol=1e-12)


def test_inertia_relief_of_a_thrust_gives_the_weight_of_the_wall_above():
    """A free cylindrical wall pushed by a thrust F on its bottom ring (no support: inertia relief). The
    d'Alembert forces of its rigid acceleration a = F / m balance it, and a section at z carries the inertia
    of the wall above: N_zz = -F (H - z) / (H perimeter) at the quads' centres."""
    H, nt = 2.0, 12
    wall = cylinder_wall(0.8, np.linspace(0.0, H, 7), nt, E=E, nu=NU, t=0.003, rho=RHO)
    model = wall.model()
    F = 1.0e5
    bottom = np.flatnonzero(wall.nodes[:, 2] == 0.0)
    f = np.zeros(wall.n_dof)
    f[6 * bottom + 2] = F / bottom.size
    res = static_resultants(wall, f, model=model)
    X = rigid(wall, (0, 0, 0))
    balance = X.T @ res.load
    assert np.abs(balance).max() < 1e-9 * F
    a = F / (RHO * 0.003 * H * nt * 2 * 0.8 * np.sin(np.pi / nt))
    np.testing.assert_allclose(res.load - f, -a * (model.mass @ X[:, 2]), atol=1e-9 * F)   # -M X a
    perimeter = nt * 2 * 0.8 * np.sin(np.pi / nt)
    zc = wall.nodes[wall.quads, 2].mean(axis=1)
    np.testing.assert_allclose(res.resultants.mean(axis=1)[:, 1], -F * (H - zc) / (H * perimeter), rtol=1e-7)
    np.testing.assert_allclose(model.stiffness @ res.u, res.load, atol=1e-9 * F)     # equilibrium
    assert np.abs(X.T @ res.u).max() < 1e-12 * np.abs(res.u).max()                     # no rigid part


def test_balancing_on_a_support_and_refusals():
    wall = cylinder_wall(0.8, [0.0, 0.5, 1.0], 8, E=E, nu=NU, t=0.003, rho=RHO)
    model = wall.model()
    rng = np.random.default_rng(2)
    f = rng.standard_normal(wall.n_dof)
    top = np.flatnonzero(wall.nodes[:, 2] == 1.0)
    out = self_equilibrated(wall, f, support=top)
    X = rigid(wall, (0.2, -0.1, 0.4))
    assert np.abs(X.T @ out).max() < 1e-12 * np.abs(f).sum()
    changed = np.flatnonzero(out != f)
    assert set(changed) <= set((6 * top[:, None] + np.arange(3)).ravel())
    support = isostatic_support(wall)
    assert support.size == 6 and np.linalg.matrix_rank(X[support]) == 6
    with pytest.raises(InputError, match="not self-equilibrated"):
        free_free_static(wall, model.stiffness, f)
    with pytest.raises(InputError, match="one line"):
        self_equilibrated(wall, f, support=top[:2])
    with pytest.raises(InputError, match="support nodes or the mass"):
        self_equilibrated(wall, f)
    with pytest.raises(InputError, match="Gauss point"):
        shell_geometric_stiffness(wall, np.zeros((3, 3)))


def test_closed_box_under_internal_pressure_in_a_membrane_state_has_no_rigid_residual():
    """A closed box of one quad per face (0.2 x 0.3 x 0.25 m) under an internal follower pressure p0: the
    walls stretch without bending (transverse shear and drilling forces zero), so K^g_follower from the static
    solve and the load stiffness K^cor of the same pressure do no work in any rigid motion, and K^cor of the
    closed volume is symmetric."""
    p0 = 2.0e5
    nodes, quads = box_shell_mesh(0.2, 0.3, 0.25, [-0.1, 0.1], [-0.15, 0.15], [0.0, 0.25])
    box = ShellMesh(nodes, quads, E=E, nu=NU, t=0.002, rho=RHO)
    f = internal_pressure_loads(box, p0)
    res = static_resultants(box, f)
    KG = shell_geometric_stiffness(box, res.resultants)
    Kc = internal_pressure_load_stiffness(box, p0)
    X = rigid(box, (0.05, -0.02, 0.1))
    scale = max(np.abs(KG @ X).max(), np.abs(Kc @ X).max())
    assert scale > 0.1 * p0 * 0.2 * 0.3                                   # both are of the pressure's size
    assert np.abs((KG + Kc) @ X).max() < 1e-13 * scale                    # measured 2e-15
    np.testing.assert_allclose(Kc.toarray(), Kc.T.toarray(), atol=1e-13 * abs(Kc).max())
    fm = membrane_nodal_forces(box, res.resultants)
    np.testing.assert_allclose(fm, f.reshape(-1, 6)[:, :3], atol=1e-12 * np.abs(fm).max())   # membrane only


def test_refined_pressurised_box_leaves_the_rotated_shear_forces():
    """The same box, 4 quads across each face: the flat panels bend and carry part of the pressure by
    transverse shear (nodal forces f^s = f - f^m). The membrane K^g gives theta x f^m and K^cor -theta x f, so
    (K^g + K^cor) X_theta = -theta x f^s exactly, with f^s from the membrane nodal forces computed here; it is
    not small (a membrane-only K^g does not balance a follower pressure on bending walls)."""
    p0 = 2.0e5
    nodes, quads = box_shell_mesh(0.2, 0.3, 0.25, np.linspace(-0.1, 0.1, 5), np.linspace(-0.15, 0.15, 5),
                                  np.linspace(0.0, 0.25, 5))
    box = ShellMesh(nodes, quads, E=E, nu=NU, t=0.002, rho=RHO)
    f = internal_pressure_loads(box, p0)
    res = static_resultants(box, f)
    KG = shell_geometric_stiffness(box, res.resultants)
    Kc = internal_pressure_load_stiffness(box, p0)
    np.testing.assert_allclose(Kc.toarray(), Kc.T.toarray(), atol=1e-13 * abs(Kc).max())
    X = rigid(box, (0.05, -0.02, 0.1))
    fs = f.reshape(-1, 6)[:, :3] - membrane_nodal_forces(box, res.resultants)
    scale = np.abs(KG @ X).max()
    for j in (3, 4, 5):
        r = ((KG + Kc) @ X[:, j]).reshape(-1, 6)
        np.testing.assert_allclose(r[:, :3], -np.cross(np.eye(3)[j - 3], fs), atol=1e-11 * scale)
        assert not r[:, 3:].any()
    assert np.abs((KG + Kc) @ X).max() > 0.3 * scale                      # measured 0.75
    assert np.abs((KG + Kc) @ X[:, :3]).max() < 1e-12 * scale             # translations: none


def test_open_cylinder_under_internal_pressure_is_membrane_and_balanced_but_nonsymmetric():
    """An open wall (16 facets, radius 1, 4 rows) under an internal follower pressure p0: hoop N = p0 r
    (r = R cos(pi / 16), the facets' distance from the axis), no axial N, (K^g + K^cor) X = 0, and K^cor of
    the open surface is not symmetric."""
    p0, R, nt = 3.0e5, 1.0, 16
    wall = cylinder_wall(R, np.linspace(0.0, 1.2, 5), nt, E=E, nu=NU, t=0.003, rho=RHO)
    res = static_resultants(wall, internal_pressure_loads(wall, p0), support=np.arange(nt))
    np.testing.assert_allclose(res.resultants[..., 0], p0 * R * np.cos(np.pi / nt), rtol=1e-9)
    assert np.abs(res.resultants[..., 1:]).max() < 1e-9 * p0 * R
    KG = shell_geometric_stiffness(wall, res.resultants)
    Kc = internal_pressure_load_stiffness(wall, p0)
    X = rigid(wall, (0.1, 0.2, -0.5))
    scale = np.abs(KG @ X).max()
    assert np.abs((KG + Kc) @ X).max() < 1e-10 * scale
    assert abs(Kc - Kc.T).max() > 0.5 * abs(Kc).max()
