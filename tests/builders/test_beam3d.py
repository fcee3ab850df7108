"""Tests of the 3D Euler-Bernoulli frame builder, each against an independent reference.

References: geometric rigid-body vectors of docs/method.md section 3 (built here, not by the library),
Euler-Bernoulli / rod / shaft closed forms, the line-mass inertia integrals, the K^g residual moment
-N L of docs/method.md section 6, the Euler buckling load of a cantilever and the planar beam of beam2d.
"""
from __future__ import annotations

import doctest

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

from freefree.builders import beam2d
from freefree.builders import beam3d as beam3d_module
from freefree.builders.beam2d import planar_beam
from freefree.builders.beam3d import beam3d
from freefree.errors import InputError

BETA_FREE_FREE = (4.7300408, 7.8532046)          # free-free Euler-Bernoulli beta_n L


# ---- independent helpers -----------------------------------------------------------------------
def skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rigid_vectors(node_xyz, p0):
    """X_nr (6 n_nodes x 6) of docs/method.md section 3 for grids at node_xyz, ERD point p0."""
    blocks = []
    for p in np.asarray(node_xyz, dtype=float):
        r = p - np.asarray(p0, dtype=float)
        x = np.zeros((6, 6))
        x[:3, :3] = np.eye(3)
        x[:3, 3] = [0.0, -r[2], r[1]]        # theta_x -> (0, -r_z, r_y)
        x[:3, 4] = [r[2], 0.0, -r[0]]        # theta_y -> (r_z, 0, -r_x)
        x[:3, 5] = [-r[1], r[0], 0.0]        # theta_z -> (-r_y, r_x, 0)
        x[3:, 3:] = np.eye(3)
        blocks.append(x)
    return np.vstack(blocks)


def random_rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def line(start, end, n):
    return np.linspace(np.asarray(start, float), np.asarray(end, float), n + 1)


def rows(model, comps):
    return np.flatnonzero(np.isin(model.dofs.component, comps))


def dense(a):
    return a.toarray()


PROPS = dict(E=2.0e3, G=0.8e3, A=0.5, Iy=0.02, Iz=0.035, J=0.05, mass_per_length=1.5)
BENT = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [1.8, 1.0, 0.3], [2.0, 1.9, 1.2],
                 [1.5, 2.6, 2.0], [0.7, 2.9, 2.4]])
OBLIQUE = line([0.1, -0.3, 0.2], [1.3, 0.9, 2.0], 6)
GEOMETRIES = {"along_x": line([0, 0, 0], [2, 0, 0], 6), "along_z": line([0, 0, 0], [0, 0, 2], 6),
              "oblique": OBLIQUE, "bent": BENT}


# ---- rigid-body behaviour ----------------------------------------------------------------------
@pytest.mark.parametrize("name", GEOMETRIES)
def test_stiffness_kills_rigid_vectors_and_has_six_zero_eigenvalues(name):
    nodes = GEOMETRIES[name]
    n_el = len(nodes) - 1
    model = beam3d(nodes=nodes, **{**PROPS, "Iz": np.linspace(0.03, 0.05, n_el)})
    K = dense(model.stiffness)
    X = rigid_vectors(nodes, p0=[0.4, -1.1, 0.7])
    assert np.abs(K @ X).max() <= 1e-12 * np.abs(K).max() * np.abs(X).max()
    assert np.abs(K - K.T).max() <= 1e-13 * np.abs(K).max()
    lam = np.linalg.eigvalsh(K)
    zero = np.abs(lam) <= 1e-10 * lam.max()
    assert zero.sum() == 6
    assert lam.min() >= -1e-10 * lam.max()
    assert lam[~zero].min() > 1e-6 * lam.max()          # a clear gap to the elastic spectrum


def test_rotated_beam_is_the_rotated_matrices():
    nodes = line([0, 0, 0], [2, 0, 0], 5)
    R = random_rotation(7)
    base = beam3d(nodes=nodes, orientation=[0, 1, 0], compression=3.0, **PROPS)
    turned = beam3d(nodes=nodes @ R.T, orientation=R @ [0, 1, 0], compression=3.0, **PROPS)
    Q = np.kron(np.eye(2 * len(nodes)), R)            # R on every translation and rotation triple
    for a, b in ((base.stiffness, turned.stiffness), (base.mass, turned.mass),
                 (base.geometric_stiffness["dead"], turned.geometric_stiffness["dead"]),
                 (base.follower_correction, turned.follower_correction)):
        assert np.allclose(dense(b), Q @ dense(a) @ Q.T, rtol=0, atol=1e-12 * np.abs(dense(a)).max())


# ---- frequencies ---------------------------------------------------------------------------------
def _block_eigs(model, comps):
    idx = rows(model, comps)
    K, M = dense(model.stiffness), dense(model.mass)
    other = np.setdiff1d(np.arange(K.shape[0]), idx)
    assert np.all(K[np.ix_(idx, other)] == 0) and np.all(M[np.ix_(idx, other)] == 0)   # decoupled
    return np.sort(sla.eigh(K[np.ix_(idx, idx)], M[np.ix_(idx, idx)], eigvals_only=True))


@pytest.fixture(scope="module")
def uniform_beam():
    L, n_el = 2.0, 40
    props = dict(E=7.0e4, G=2.6e4, A=0.3, Iy=0.011, Iz=0.027, J=0.02, mass_per_length=2.5,
                 rotary_inertia=0.4)
    return L, n_el, props, beam3d(nodes=line([0, 0, 0], [L, 0, 0], n_el), **props)


@pytest.mark.parametrize("comps, inertia", [((2, 6), "Iz"), ((3, 5), "Iy")])
def test_bending_frequencies_match_euler_bernoulli_free_free(uniform_beam, comps, inertia):
    L, _, p, model = uniform_beam
    lam = _block_eigs(model, comps)
    assert np.all(np.abs(lam[:2]) < 1e-8 * lam[2])                # translation + rotation
    EI, m = p["E"] * p[inertia], p["mass_per_length"]
    f_ref = np.array(BETA_FREE_FREE) ** 2 * np.sqrt(EI / (m * L**4)) / (2 * np.pi)
    f = np.sqrt(lam[2:4]) / (2 * np.pi)
    # Hermite cubics converge as h^4 from above: with 40 elements the error is 1.1e-7 and 1.0e-6
    assert np.all(f >= f_ref * (1 - 1e-8)) and np.allclose(f, f_ref, rtol=1e-5, atol=0)


@pytest.mark.parametrize("comp, stiff, inertia", [(1, ("E", "A"), "mass_per_length"),
                                                  (4, ("G", "J"), "rotary_inertia")])
def test_axial_and_torsion_frequencies_match_closed_form(uniform_beam, comp, stiff, inertia):
    L, n_el, p, model = uniform_beam
    lam = _block_eigs(model, (comp,))
    assert abs(lam[0]) < 1e-8 * lam[1]
    c = np.sqrt(p[stiff[0]] * p[stiff[1]] / p[inertia])
    n = np.array([1.0, 2.0])
    omega = np.sqrt(lam[1:3])
    exact = n * np.pi / L * c
    # consistent-mass linear elements overestimate by about (n pi h / L)^2 / 24: 2.6e-4 and 1.0e-3 here
    rel = omega / exact - 1.0
    assert np.all(rel > 0) and np.all(rel < 1.1 * (n * np.pi / n_el) ** 2 / 24)
    assert rel[0] < 1e-3
    # and exactly the discrete dispersion of that mesh (nodal shapes cos(k x) are exact eigenvectors)
    kh = n * np.pi / n_el
    h = L / n_el
    discrete = c / h * np.sqrt(6 * (1 - np.cos(kh)) / (2 + np.cos(kh)))
    assert np.allclose(omega, discrete, rtol=1e-9, atol=0)


def test_default_rotary_inertia_is_mass_times_polar_radius_of_gyration():
    nodes = line([0, 0, 0], [1, 0, 0], 3)
    m = beam3d(nodes=nodes, **PROPS)
    m2 = beam3d(nodes=nodes, **PROPS, rotary_inertia=PROPS["mass_per_length"] * (PROPS["Iy"] + PROPS["Iz"])
                / PROPS["A"])
    assert np.array_equal(dense(m.mass), dense(m2.mass))


# ---- rigid-body mass -----------------------------------------------------------------------------
def rigid_mass_reference(nodes, mu, rho_j, lumped, p0):
    """6x6 rigid mass about p0 of line masses on the polyline plus point masses (closed form)."""
    mass, first, second, rot = 0.0, np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))
    for e, (a, b) in enumerate(zip(nodes[:-1] - p0, nodes[1:] - p0)):
        d = b - a
        L = np.linalg.norm(d)
        mass += mu[e] * L
        first += mu[e] * L * (a + b) / 2
        second += mu[e] * L * (np.outer(a, a) + (np.outer(a, d) + np.outer(d, a)) / 2 + np.outer(d, d) / 3)
        rot += rho_j[e] * L * np.outer(d, d) / L**2
    for node, (pm, ixx, iyy, izz) in lumped.items():
        r = nodes[node] - p0
        mass += pm
        first += pm * r
        second += pm * np.outer(r, r)
        rot += np.diag([ixx, iyy, izz])
    out = np.zeros((6, 6))
    out[:3, :3] = mass * np.eye(3)
    out[:3, 3:] = -skew(first)
    out[3:, :3] = skew(first)
    out[3:, 3:] = np.trace(second) * np.eye(3) - second + rot
    return out


def test_rigid_mass_of_a_line_about_its_end():
    L, mu, rho_j = 3.0, 2.0, 0.25
    nodes = line([0, 0, 0], [0, 0, L], 8)
    model = beam3d(nodes=nodes, **{**PROPS, "mass_per_length": mu}, rotary_inertia=rho_j)
    X = rigid_vectors(nodes, p0=nodes[0])
    mrr = X.T @ dense(model.mass) @ X
    assert np.allclose(np.diag(mrr), [mu * L] * 3 + [mu * L**3 / 3, mu * L**3 / 3, rho_j * L], rtol=1e-13)
    assert np.isclose(mrr[0, 4], mu * L**2 / 2, rtol=1e-13)      # c.g. at L/2: x translation - theta_y
    assert np.isclose(mrr[1, 3], -mu * L**2 / 2, rtol=1e-13)


@pytest.mark.parametrize("name", ["oblique", "bent"])
def test_rigid_mass_matrix_matches_line_integrals(name):
    nodes = GEOMETRIES[name]
    n_el = len(nodes) - 1
    mu, rho_j = np.linspace(1.0, 2.0, n_el), np.linspace(0.1, 0.3, n_el)
    lumped = {3: (4.0, 0.5, 0.6, 0.7), 1 + n_el: (1.5, 0.0, 0.2, 0.0)}
    model = beam3d(nodes=nodes, **{**PROPS, "mass_per_length": mu}, rotary_inertia=rho_j,
                   lumped_masses=lumped, first_grid=1)
    p0 = np.array([0.3, 0.5, -0.2])
    X = rigid_vectors(nodes, p0)
    ref = rigid_mass_reference(nodes, mu, rho_j, {g - 1: v for g, v in lumped.items()}, p0)
    assert np.allclose(X.T @ dense(model.mass) @ X, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    M = dense(model.mass)
    assert np.abs(M - M.T).max() == 0 and np.linalg.eigvalsh(M).min() > 0


# ---- geometric stiffness and follower correction -------------------------------------------------
def test_single_element_residual_forces_follow_method_section_6():
    N, l, th = 5.0, 0.7, 1e-3
    model = beam3d(nodes=[[0, 0, 0], [l, 0, 0]], compression=N, **PROPS)
    KG, KC = dense(model.geometric_stiffness["dead"]), dense(model.follower_correction)
    X = rigid_vectors([[0, 0, 0], [l, 0, 0]], [0, 0, 0])
    for col, comp in ((5, 1), (4, 2)):          # theta_z moves +y, theta_y moves -z
        f = KG @ X[:, col] * th
        sign = 1.0 if col == 5 else -1.0
        expected = np.zeros(12)
        expected[comp], expected[6 + comp] = sign * N * th, -sign * N * th
        assert np.allclose(f, expected, rtol=0, atol=1e-15)
        assert np.allclose((KG + KC) @ X[:, col], 0, atol=1e-14)


@pytest.mark.parametrize("p0", [[0.0, 0.0, 0.0], [0.3, -0.2, 0.5]])
def test_residual_moments_of_a_compressed_beam_along_z(p0):
    N, L = 40.0, 2.5
    nodes = line([0, 0, 0], [0, 0, L], 10)
    model = beam3d(nodes=nodes, compression=N, **PROPS)
    KG, KC = dense(model.geometric_stiffness["dead"]), dense(model.follower_correction)
    X = rigid_vectors(nodes, p0)
    assert np.allclose(X.T @ KG @ X, np.diag([0, 0, 0, -N * L, -N * L, 0]), rtol=0, atol=1e-12 * N * L)
    assert np.abs(X.T @ (KG + KC) @ X).max() < 1e-12 * N * L
    assert np.abs((KG + KC) @ X).max() < 1e-12 * N
    assert np.abs(KG - KG.T).max() == 0 and np.abs(KC - KC.T).max() > 0     # K^cor nonsymmetric
    fol = model.geometric_stiffness["follower"]
    assert fol is not model.geometric_stiffness["dead"] and np.array_equal(dense(fol), KG)


@pytest.mark.parametrize("name", GEOMETRIES)
def test_follower_correction_kills_all_rigid_residuals(name):
    nodes = GEOMETRIES[name]
    n_el = len(nodes) - 1
    N = np.linspace(-20.0, 50.0, n_el)                   # tension and compression mixed
    model = beam3d(nodes=nodes, compression=N, **PROPS)
    KG, KC = dense(model.geometric_stiffness["dead"]), dense(model.follower_correction)
    X = rigid_vectors(nodes, [1.0, -0.5, 0.3])
    assert np.abs((KG + KC) @ X).max() < 1e-12 * np.abs(N).max() * np.abs(X).max()
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    # rotation about the ERD point: residual work -sum N_e l_e sin^2(angle(theta, element axis))
    axes = np.diff(nodes, axis=0) / lengths[:, None]
    theta = np.array([0.3, -0.8, 0.5])
    q = X[:, 3:] @ theta
    sin2 = 1 - (axes @ theta / np.linalg.norm(theta)) ** 2
    assert np.isclose(q @ KG @ q, -np.sum(N * lengths * sin2) * theta @ theta, rtol=1e-12)


@pytest.mark.parametrize("Iy, Iz", [(0.01, 0.03), (0.03, 0.01)])
def test_cantilever_buckles_at_the_euler_load(Iy, Iz):
    L, n_el = 2.0, 10
    props = {**PROPS, "Iy": Iy, "Iz": Iz}
    nodes = line([0, 0, 0], [0, 0, L], n_el)
    K = dense(beam3d(nodes=nodes, **props).stiffness)[6:, 6:]               # clamp grid 1
    KG1 = dense(beam3d(nodes=nodes, compression=1.0, **props).geometric_stiffness["dead"])[6:, 6:]

    def lowest(N):
        return np.linalg.eigvalsh(K + N * KG1)[0]

    p_cr = np.pi**2 * props["E"] * min(Iy, Iz) / (4 * L**2)
    assert lowest(0.995 * p_cr) > 0 > lowest(1.005 * p_cr)
    assert abs(brentq(lowest, 0.5 * p_cr, 1.5 * p_cr, xtol=1e-12 * p_cr) / p_cr - 1) < 5e-3
    # the stiff plane buckles at its own Euler load: second critical load of -KG1 x = (1/N) K x
    mu = np.sort(sla.eigh(-KG1, K, eigvals_only=True))[::-1]
    assert np.allclose(1 / mu[:2], np.pi**2 * props["E"] * np.array(sorted([Iy, Iz])) / (4 * L**2),
                       rtol=5e-3)


# ---- beam2d consistency --------------------------------------------------------------------------
def _compare_with_planar(comps, sign_pattern, inertia):
    n_el, L, mu, EI, N = 10, 1.0, 10.0, 1000.0, 2000.0
    props = {**PROPS, "mass_per_length": mu, inertia: EI / PROPS["E"]}
    m3 = beam3d(nodes=line([0, 0, 0], [L, 0, 0], n_el), compression=N, **props)
    m2 = planar_beam(n_elements=n_el, length=L, mass_per_length=mu, EI=EI, compression=N)
    idx = np.flatnonzero(np.isin(m3.dofs.component, comps))
    s = np.tile(sign_pattern, n_el + 1)
    for a3, a2 in ((m3.mass, m2.mass), (m3.stiffness, m2.stiffness),
                   (m3.geometric_stiffness["dead"], m2.geometric_stiffness["dead"]),
                   (m3.geometric_stiffness["follower"], m2.geometric_stiffness["follower"]),
                   (m3.follower_correction, m2.follower_correction)):
        ref = s[:, None] * dense(a2) * s[None, :]
        assert np.abs(dense(a3)[np.ix_(idx, idx)] - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.allclose(m3.dofs.xyz[idx], m2.dofs.xyz)


def test_beam_along_x_matches_planar_beam_in_the_xy_plane():
    _compare_with_planar((2, 6), [1.0, 1.0], "Iz")


def test_beam_along_x_matches_planar_beam_in_the_xz_plane_with_theta_y_sign():
    _compare_with_planar((3, 5), [1.0, -1.0], "Iy")      # theta_y = -dw/dx


def test_planar_element_matrices_are_reused_without_change():
    l = 0.3
    m3 = beam3d(nodes=[[0, 0, 0], [l, 0, 0]], compression=7.0, **PROPS)
    idx = [1, 5, 7, 11]
    assert np.array_equal(dense(m3.stiffness)[np.ix_(idx, idx)],
                          beam2d.element_stiffness(l, PROPS["E"] * PROPS["Iz"]))
    assert np.array_equal(dense(m3.follower_correction)[np.ix_(idx, idx)],
                          beam2d.element_follower_correction(7.0))


# ---- DOF table, lumped masses, orientation -------------------------------------------------------
def test_dof_table_and_lumped_masses():
    nodes = line([0, 0, 0], [0, 0, 1], 3)
    model = beam3d(nodes=nodes, first_grid=101, lumped_masses={102: (2.0, 0.1, 0.2, 0.3)}, **PROPS)
    d = model.dofs
    assert d.grid.tolist() == [g for g in range(101, 105) for _ in range(6)]
    assert d.component.tolist() == [1, 2, 3, 4, 5, 6] * 4
    assert np.array_equal(d.xyz, np.repeat(nodes, 6, axis=0))
    bare = beam3d(nodes=nodes, first_grid=101, **PROPS)
    diff = dense(model.mass) - dense(bare.mass)
    assert np.allclose(np.diag(diff)[6:12], [2, 2, 2, 0.1, 0.2, 0.3])
    assert np.abs(diff - np.diag(np.diag(diff))).max() == 0
    assert np.abs(np.diag(diff)[[*range(6), *range(12, 24)]]).max() == 0
    for a in (model.mass, model.stiffness, model.geometric_stiffness["dead"], model.follower_correction):
        assert a.format == "csr"


def test_orientation_sets_which_inertia_bends_where():
    nodes = line([0, 0, 0], [0, 0, 1], 4)
    a = beam3d(nodes=nodes, orientation=[0, 1, 0], **PROPS)          # local y = basic y: Iz bends in y
    b = beam3d(nodes=nodes, orientation=[1, 0, 0], **PROPS)          # local y = basic x: Iz bends in x
    ka, kb = dense(a.stiffness), dense(b.stiffness)
    ty = rows(a, (2,))
    tx = rows(a, (1,))
    assert np.allclose(ka[np.ix_(ty, ty)], kb[np.ix_(tx, tx)], rtol=1e-13)
    assert not np.allclose(ka[np.ix_(ty, ty)], ka[np.ix_(tx, tx)])


def test_default_orientation_handles_polylines_along_all_axes():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1.0]])
    model = beam3d(nodes=nodes, **PROPS)
    lam = np.linalg.eigvalsh(dense(model.stiffness))
    assert (np.abs(lam) <= 1e-10 * lam.max()).sum() == 6


# ---- input validation ----------------------------------------------------------------------------
@pytest.mark.parametrize("change, match", [
    (dict(nodes=[[0, 0, 0]]), "nodes"),
    (dict(nodes=[[0, 0], [1, 0]]), "nodes"),
    (dict(nodes=[[0, 0, 0], [1, 0]]), "nodes"),
    (dict(nodes=[[0, 0, 0], [1, 0, 0], [1, 0, 0]]), r"element 1 .*zero length"),
    (dict(nodes=[[0, 0, 0], [np.nan, 0, 0]]), "nodes"),
    (dict(E=0.0), "E must be positive"),
    (dict(G=-1.0), "G must be positive"),
    (dict(A=[1.0, 0.0]), r"A must be positive.*element 1"),
    (dict(Iy=-0.1), "Iy"),
    (dict(Iz=0.0), "Iz"),
    (dict(J=0.0), "J"),
    (dict(mass_per_length=0.0), "mass_per_length"),
    (dict(rotary_inertia=-1.0), "rotary_inertia"),
    (dict(E=[1.0, 2.0, 3.0]), r"E must be one number or one per element \(2\)"),
    (dict(compression=[1.0]), "compression"),
    (dict(compression=np.inf), "compression"),
    (dict(orientation=[2.0, 0.0, 0.0]), r"orientation .* parallel to element 0"),
    (dict(orientation=[0.0, 0.0, 0.0]), "orientation"),
    (dict(orientation=[0.0, 1.0]), "orientation"),
    (dict(lumped_masses={9: (1.0, 0, 0, 0)}), r"lumped_masses: grid 9"),
    (dict(lumped_masses={1: (1.0, 0, 0)}), r"lumped_masses\[1\]"),
    (dict(first_grid=1.5), "first_grid"),
    (dict(first_grid="one"), "first_grid"),
])
def test_bad_input_names_the_parameter(change, match):
    kwargs = dict(nodes=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], **PROPS)
    kwargs.update(change)
    with pytest.raises(InputError, match=match):
        beam3d(**kwargs)


def test_docstring_example_runs():
    result = doctest.testmod(beam3d_module)
    assert result.attempted > 0 and result.failed == 0
