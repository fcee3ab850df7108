"""Liquid in a rigid tank (freefree.fluids): closed forms, gravity potential, ERD and control (issue 5)."""
import numpy as np
import pytest
import scipy.linalg as la
from scipy.special import jnp_zeros

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare
from freefree.control import phi_mr
from freefree.errors import InputError
from freefree.fluids import merge, rigid_tank, rigid_tank_liquid

G = 9.81
RHO = 1000.0
GRID_DOF = [(1, c) for c in range(1, 7)]


def distinct(values, tol=2e-3):
    out = []
    for v in values:
        if not out or abs(v - out[-1]) > tol * abs(v):
            out.append(v)
    return np.array(out)


def clamped(liquid):
    """Eigen solution of the tank held fixed (w = 0): f-set only, volume constraint eliminated."""
    return la.eigh(liquid.stiffness[6:, 6:], liquid.mass[6:, 6:])


def torsion_constant(p, q):
    """Saint-Venant torsion constant of a p x q rectangle."""
    p, q = max(p, q), min(p, q)
    n = np.arange(1, 400, 2)
    return p * q ** 3 * (1 / 3 - 64 * q / (np.pi ** 5 * p) * np.sum(np.tanh(n * np.pi * p / (2 * q)) / n ** 5))


@pytest.fixture(scope="module")
def box():
    return rigid_tank_liquid("box", (0.2, 0.3, 0.25), 0.2, RHO, G, position=(0.3, -0.2, 1.0))


@pytest.fixture(scope="module")
def box_coarse():
    return rigid_tank_liquid("box", (0.2, 0.3, 0.25), 0.2, RHO, G, position=(0.3, -0.2, 1.0), n=8)


@pytest.fixture(scope="module")
def cylinder():
    return rigid_tank_liquid("cylinder", (0.1, 0.2), 0.15, RHO, G, position=(0.0, 0.5, 0.0))


@pytest.fixture(scope="module")
def paper_tank():
    """docs/method.md 8 box tank with rigid walls: the liquid (coarse mesh) and the wall mass as a rigid body."""
    liquid = rigid_tank_liquid("box", (0.2, 0.2, 0.25), 0.2, RHO, G, n=8)
    wall = 2700 * 0.001 * (2 * 0.2 * 0.2 + 4 * 0.2 * 0.25)
    return liquid, rigid_tank(liquid, wall, (0, 0, 0.125), (0.02, 0.02, 0.02))


def erd_model(liquid, structure, point):
    merged = merge(structure, liquid, erd_point=point)
    return prepare(merged.to_model(), ErdSettings(point, (1, 2, 3, 4, 5, 6), GRID_DOF)), merged


# ---- rigid clamped tanks against closed forms -------------------------------------------------------
def box_closed_form(a, b, h):
    ks = sorted({round(np.pi * np.hypot(i / a, j / b), 12) for i in range(6) for j in range(6) if i + j})
    return np.array([G * k * np.tanh(k * h) for k in ks])


def test_box_sloshing_first_three_modes_within_1_percent_and_converging(box, box_coarse):
    exact = box_closed_form(0.2, 0.3, 0.2)[:3]
    err = distinct(clamped(box)[0])[:3] / exact - 1
    err_coarse = distinct(clamped(box_coarse)[0])[:3] / exact - 1
    assert np.all(np.abs(err) < 0.01), err                       # omega^2, default mesh (n = 12)
    assert np.all(err > 0) and np.all(err < 0.6 * err_coarse)    # from above, O(h^2)


def test_cylinder_sloshing_first_three_modes_within_1_percent_and_converging(cylinder):
    R, h = 0.1, 0.15
    xi = np.sort(np.concatenate([jnp_zeros(m, 2) for m in (1, 2, 3)] + [[3.8317060]]))
    exact = G * xi / R * np.tanh(xi * h / R)
    lam, V = clamped(cylinder)
    err = distinct(lam)[:3] / exact[:3] - 1                       # J1', J2', J0' roots 1.8412, 3.0542, 3.8317
    assert np.all(np.abs(err) < 0.01), err
    coarse = rigid_tank_liquid("cylinder", (0.1, 0.2), 0.15, RHO, G, position=(0.0, 0.5, 0.0), n=5)
    err_coarse = distinct(clamped(coarse)[0])[:3] / exact[:3] - 1
    assert np.all(err > 0) and np.all(err < 0.6 * err_coarse)
    # the modes that a lateral motion excites are the J1' ones (1.8412, 5.3314): pick them by participation
    Lx = V.T @ cylinder.mass[6:, 0]
    j1 = distinct(lam[Lx ** 2 > 1e-6 * np.max(Lx ** 2)])[:2]
    xi1 = jnp_zeros(1, 2)
    np.testing.assert_allclose(np.sqrt(j1), np.sqrt(G * xi1 / R * np.tanh(xi1 * h / R)), rtol=0.01)   # frequency


@pytest.mark.parametrize("shape", ["box", "cylinder"])
def test_first_mode_effective_mass_and_height_match_spring_mass_analog(shape, box, cylinder):
    liquid = box if shape == "box" else cylinder
    h, m = liquid.fill_height, liquid.liquid_mass
    lam, V = clamped(liquid)
    X = liquid._rigid(liquid.position)             # ERD rigid vectors about the bottom centre
    L_x = V.T @ (liquid.mass @ X)[6:, 0]
    i = int(np.argmax(L_x ** 2))
    if shape == "box":
        a = liquid.dims[0]
        k = np.pi / a
        m1 = m * 8 * np.tanh(np.pi * h / a) / (np.pi ** 3 * h / a)
    else:
        R = liquid.dims[0]
        xi = jnp_zeros(1, 1)[0]
        k = xi / R
        m1 = m * 2 * np.tanh(xi * h / R) / (xi * (xi ** 2 - 1) * h / R)
    kh = k * h
    assert lam[i] == pytest.approx(G * k * np.tanh(kh), rel=0.01)
    assert L_x[i] ** 2 == pytest.approx(m1, rel=0.01)
    # height of the sloshing mass above the bottom, walls + bottom pressure (Housner, IBP), from the
    # absolute coupling (surface not moving with the tank)
    h_ibp = h * (1 - (np.cosh(kh) - 2) / (kh * np.sinh(kh)))
    assert (V[:, i] @ liquid.mass[6:, 4]) / L_x[i] == pytest.approx(h_ibp, rel=0.005)
    # in the ERD participation the surface turns with the tank, adding the surface flux: h (1 - 2 tanh(kh/2)/kh)
    L_th = V[:, i] @ (liquid.mass @ X)[6:, 4]
    assert L_th / L_x[i] == pytest.approx(h * (1 - 2 * np.tanh(kh / 2) / kh), rel=0.01)


def test_mass_cg_and_inertia(box, box_coarse, cylinder):
    for liquid, volume in ((box, 0.2 * 0.3 * 0.2), (cylinder, np.pi * 0.01 * 0.15)):
        m = RHO * volume
        assert liquid.liquid_mass == pytest.approx(m, rel=1e-14)
        X = liquid._rigid(liquid.position)
        rbm = X.T @ liquid.mass @ X                            # X'MX about the bottom centre
        np.testing.assert_allclose(np.diag(rbm)[:3], m, rtol=1e-12)
        zc = liquid.fill_height / 2
        assert rbm[1, 3] / m == pytest.approx(-zc, rel=1e-12)   # (y, theta_x) = -m z_cg
        assert rbm[0, 4] / m == pytest.approx(zc, rel=1e-12)    # (x, theta_y) = m z_cg
        assert abs(rbm[1, 5]) + abs(rbm[2, 4]) < 1e-12 * m      # c.g. on the axis
        np.testing.assert_allclose(liquid.cg, liquid.position + [0, 0, zc], atol=1e-15)
    a, b, h, m = 0.2, 0.3, 0.2, box.liquid_mass
    np.testing.assert_allclose(np.diag(box.rigid_inertia_cg), m / 12 * np.array([b*b + h*h, a*a + h*h, a*a + b*b]))
    # potential-flow (Zhukovsky) inertia of a prism: rho L (I_p - J_t); converging from below
    closed = RHO * np.array([a * (b * h * (b*b + h*h) / 12 - torsion_constant(b, h)),
                             b * (a * h * (a*a + h*h) / 12 - torsion_constant(a, h)),
                             h * (a * b * (a*a + b*b) / 12 - torsion_constant(a, b))])
    err = np.diag(box.potential_inertia(box.cg)) / closed - 1
    err_coarse = np.diag(box_coarse.potential_inertia(box.cg)) / closed - 1
    assert np.all(err < 0) and np.all(err > -0.05) and np.all(np.abs(err) < np.abs(err_coarse))
    # a circular cylinder's liquid does not turn with it about its axis
    assert abs(cylinder.potential_inertia(cylinder.cg)[2, 2]) < 1e-12 * cylinder.rigid_inertia_cg[2, 2]


# ---- gravity potential -------------------------------------------------------------------------------
def test_alpha_is_minus_m_g_h_and_moves_with_the_erd_point(paper_tank):
    liquid, structure = paper_tank
    m = liquid.liquid_mass
    em, _ = erd_model(liquid, structure, (0, 0, 0))
    K = em.stiffness([])[0].rr
    expected = np.diag([0, 0, 0, -m * G * 0.1, -m * G * 0.1, 0])
    assert K[3, 3] == pytest.approx(-7.848, rel=1e-9)
    np.testing.assert_allclose(K, expected, rtol=0, atol=1e-9 * 7.848)
    for p0 in ((0, 0, 0.07), (0, 0, -0.2), (0.03, -0.02, 0.3)):
        Kp = erd_model(liquid, structure, p0)[0].stiffness([])[0].rr
        dh = -p0[2]                                         # c.g. height above the ERD point changes by -z0
        assert Kp[3, 3] - K[3, 3] == pytest.approx(-m * G * dh, rel=1e-9)
        assert Kp[4, 4] - K[4, 4] == pytest.approx(-m * G * dh, rel=1e-9)
        assert Kp[3, 5] == pytest.approx(0.5 * m * G * (0 - p0[0]), abs=1e-9)
        assert Kp[4, 5] == pytest.approx(0.5 * m * G * (0 - p0[1]), abs=1e-9)
        assert abs(Kp[3, 4]) < 1e-9 and np.abs(Kp[:3]).max() < 1e-9


def twist_matrix(x):
    """4x4 se(3) matrix of the exponential coordinates (translation part v, rotation vector w)."""
    v, w = x[:3], x[3:]
    A = np.zeros((4, 4))
    A[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    A[:3, 3] = v
    return A


@pytest.mark.parametrize("p0", [(0, 0, 0), (0.04, -0.03, 0.17)])
def test_erd_krr_is_the_hessian_of_the_exact_potential_of_the_rotated_liquid(paper_tank, p0):
    """Finite differences of m g z_cg of the liquid under the exact rigid motion exp(x_r) about p0
    (the surface turning with the tank) give K_rr of the ERD model."""
    liquid, structure = paper_tank
    em, _ = erd_model(liquid, structure, p0)
    K = em.stiffness([])[0].rr
    c = np.append(liquid.cg - np.asarray(p0, float), 1.0)

    def V(x):
        return liquid.liquid_mass * G * (la.expm(twist_matrix(x)) @ c)[2]

    d = 1e-3
    H = np.zeros((6, 6))
    E = np.eye(6) * d
    for i in range(6):
        for j in range(6):
            H[i, j] = (V(E[i] + E[j]) - V(E[i] - E[j]) - V(E[j] - E[i]) + V(-E[i] - E[j])) / (4 * d * d)
    # translations (v) couple with rotations in exponential coordinates; ERD rigid vectors are rotations about
    # p0 plus translations, so compare the rotation block and check the translation rows are zero in K
    np.testing.assert_allclose(K[3:, 3:], H[3:, 3:], atol=1e-6 * 7.848)
    assert np.abs(K[:3]).max() < 1e-9


def box_exact_potential(a, b, h, theta, eps, shape_fn):
    """Exact rho g int z dV of the liquid in a box (bottom centre at the origin) turned by theta about y,
    free surface z = h + eps * eta_s(x, y) + c with c keeping the volume a b h. eta_s = x or x y, for which
    the surface height along a tank-frame column is linear in the column coordinate s (closed form)."""
    xg, wg = np.polynomial.legendre.leggauss(24)
    X, Y = np.meshgrid(xg * a / 2, xg * b / 2, indexing="ij")
    W = np.outer(wg, wg) * a * b / 4
    ct, st = np.cos(theta), np.sin(theta)
    # absolute point of tank-frame (X, Y, s): x = ct X + st s, y = Y, z = -st X + ct s
    if shape_fn == "x":
        A = st * X + eps * ct * X
        B = ct - eps * st * np.ones_like(X)
    else:
        A = st * X + eps * Y * ct * X
        B = ct - eps * Y * st
    # s* = (h + c + A) / B ; volume condition int s* = a b h fixes c
    c = (a * b * h - np.sum(W * (h + A) / B)) / np.sum(W / B)
    s = (h + c + A) / B
    return RHO * G * np.sum(W * (-st * X * s + ct * s * s / 2))


@pytest.mark.parametrize("shape_fn", ["x", "xy"])
def test_free_surface_rotation_coupling_from_exact_potential(shape_fn):
    """FD Hessian of the exact potential in (theta_y, eps) equals the liquid's absolute K on the same motion
    (tank turned about the grid at the bottom centre, surface eta = eps eta_s + volume-keeping constant)."""
    a, b, h = 0.2, 0.3, 0.2
    liquid = rigid_tank_liquid("box", (a, b, 0.25), h, RHO, G, n=4)
    d = 1e-3
    Vx = lambda t, e: box_exact_potential(a, b, h, t, e, shape_fn)
    H = np.array([[(Vx(d, 0) - 2 * Vx(0, 0) + Vx(-d, 0)) / d ** 2,
                   (Vx(d, d) - Vx(d, -d) - Vx(-d, d) + Vx(-d, -d)) / (4 * d * d)],
                  [0, (Vx(0, d) - 2 * Vx(0, 0) + Vx(0, -d)) / d ** 2]])
    H[1, 0] = H[0, 1]
    xy = liquid.dofs.xyz
    eta = xy[:, 0] if shape_fn == "x" else xy[:, 0] * xy[:, 1]
    q = np.zeros((6 + liquid.dofs.size, 2))
    q[4, 0] = 1.0
    q[6:, 1] = eta
    K2 = q.T @ liquid.stiffness @ q
    scale = liquid.liquid_mass * G * h
    np.testing.assert_allclose(K2, H, atol=1e-6 * scale)
    # and the closed form: -m g h/2 - rho g I_yy(surface) ; rho g int eta_s^2 ; no coupling
    eta2 = a ** 3 * b / 12 if shape_fn == "x" else a ** 3 * b ** 3 / 144
    np.testing.assert_allclose(H, [[-liquid.liquid_mass * G * h / 2 - RHO * G * a ** 3 * b / 12, 0],
                                   [0, RHO * G * eta2]], atol=1e-6 * scale)


# ---- free-free tank: ERD, control, mode types ----------------------------------------------------------
def test_control_removes_pendulum_modes_independent_of_erd_point(paper_tank):
    liquid, structure = paper_tank
    merged = merge(structure, liquid)
    eig = EigenSettings(n_modes=12, shape_dofs=merged.fluid_set)
    results = {}
    for p0 in ((0, 0, 0), (0.03, -0.02, 0.3)):
        em, _ = erd_model(liquid, structure, p0)
        results[p0] = [analyse_case(em, CaseSpec(control=c), eig) for c in (False, True)]
    free, ctrl = results[(0, 0, 0)]
    lam_free = np.array([m["eigenvalue"] for m in free["modes"]])
    assert np.sum(lam_free < -1.0) == 2                          # two pendulum modes
    assert sum(m["type"] == "rigid" for m in ctrl["modes"]) == 6
    assert ctrl["max_rigid_frequency_hz"] < 1e-4
    lam_c = np.array([m["eigenvalue"] for m in ctrl["modes"]])
    lam_c2 = np.array([m["eigenvalue"] for m in results[(0.03, -0.02, 0.3)][1]["modes"]])
    np.testing.assert_allclose(lam_c[6:], lam_c2[6:], rtol=1e-8)
    assert all(m["type"] == "fluid" for m in ctrl["modes"][6:])
    # sloshing modes that shift the c.g. sideways change with control, the others do not
    flex_free = sorted([m for m in free["modes"] if m["type"] == "fluid"], key=lambda m: m["eigenvalue"])
    flex_ctrl = ctrl["modes"][6:]
    # lateral shift of the liquid's c.g. in a mode: first moments of the surface displacement (the eliminated
    # point is the centre, which has no moment arm)
    A = liquid.surface_areas[liquid.surface_grids != liquid.dependent_grid]
    xy = liquid.dofs.xyz[:, :2] - liquid.position[:2]
    shapes = np.array(ctrl["mode_shapes"]["values"])[6:]
    moment = np.abs(shapes @ (A[:, None] * xy)).max(axis=1)
    lateral = moment > 1e-6 * (np.abs(shapes) @ (A * np.abs(xy).sum(axis=1)))
    assert any(lateral) and not all(lateral)
    for mf, mc, lat in zip(flex_free, flex_ctrl, lateral):
        if lat:
            assert abs(mf["eigenvalue"] / mc["eigenvalue"] - 1) > 1e-3
        else:
            assert mf["eigenvalue"] == pytest.approx(mc["eigenvalue"], rel=1e-8)


def test_controlled_rigid_rotation_keeps_the_free_surface_level(paper_tank):
    liquid, structure = paper_tank
    em, merged = erd_model(liquid, structure, (0, 0, 0))
    K = em.stiffness([])[0]
    phi = phi_mr(K)                                             # m-set part of the rigid modes {I; phi}
    f_rows = em.model.dofs.indices(merged.fluid_set)
    pos = {int(r): i for i, r in enumerate(em.m_rows)}
    Xf = em.X[f_rows].toarray()
    eta_abs = Xf + phi[[pos[int(r)] for r in f_rows]]           # absolute surface motion, xbar = T q
    for j in (3, 4):                                            # unit rotations about x and y
        assert np.ptp(Xf[:, j]) > 0.15                          # the surface turned with the tank would tilt
        assert np.ptp(eta_abs[:, j]) < 1e-10                    # ... the controlled rigid mode keeps it level
    # the same from the mode shapes of the solved rigid modes
    eig = EigenSettings(n_modes=8, shape_dofs=merged.fluid_set)
    res = analyse_case(em, CaseSpec(control=True), eig)
    shapes = np.array(res["mode_shapes"]["values"])
    for mode, s in zip(res["modes"], shapes):
        if mode["type"] == "rigid":
            assert np.ptp(s) < 1e-8 * max(1.0, np.abs(s).max())


# ---- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, word", [
    ({"fill_height": 0.3}, "fill_height"),
    ({"rho": -1000.0}, "rho"),
    ({"g": -9.81}, "g (gravity)"),
    ({"fill_height": 0.0}, "fill_height"),
    ({"shape": "sphere"}, "shape"),
    ({"dims": (0.2, 0.2)}, "dims"),
])
def test_bad_input_names_the_parameter(kwargs, word):
    args = dict(shape="box", dims=(0.2, 0.2, 0.25), fill_height=0.2, rho=RHO, g=G, n=2)
    args.update(kwargs)
    with pytest.raises(InputError, match=word.replace("(", r"\(").replace(")", r"\)")):
        rigid_tank_liquid(**args)


def test_merge_refuses_a_grid_elsewhere(paper_tank):
    liquid, structure = paper_tank
    other = rigid_tank_liquid("box", (0.2, 0.2, 0.25), 0.2, RHO, G, n=2, grid_position=(0, 0, 0.1))
    with pytest.raises(InputError, match="grid 1"):
        merge(structure, other)


def test_the_work_estimate_counts_the_mesh_it_will_build():
    """The counts of the estimate (from the parameters alone) against the mesh the builder makes: the nodes
    per level exactly, the levels within one."""
    import numpy as np
    from freefree.fluids.liquid import _check_tank, _tank_mesh, condensation_work
    for shape, dims, fill, n in (("cylinder", (1.0, 3.0), 2.0, 10), ("cylinder", (0.1, 0.3), 0.15, None),
                                 ("box", (1.0, 1.0, 3.0), 2.0, 40), ("box", (0.2, 0.3, 0.5), 0.2, None),
                                 ("box", (3.0, 1.0, 2.0), 0.1, 7)):
        w = condensation_work(shape, dims, fill, n)
        dims_f, _, h, rho, _, n_ = _check_tank("t", shape, dims, fill, 1000.0, 9.81, n)
        nodes, _, per_level, *_ = _tank_mesh(shape, dims_f, h, n_, rho, np.zeros(3))
        assert w.surface_nodes == per_level
        assert 0 <= w.levels - nodes.shape[0] // per_level <= 1, (shape, dims, n)


def test_a_liquid_mesh_beyond_the_limits_is_refused_before_it_is_built():
    """The builder itself refuses (InputError naming the counts) a mesh whose condensation would take more
    than a liquid may: at once, not after building 365k nodes and 20 GB."""
    import time
    from freefree.errors import InputError
    from freefree.fluids.liquid import rigid_tank_liquid
    t0 = time.monotonic()
    with pytest.raises(InputError, match=r"liquid: the liquid mesh gives 364,857 nodes .* use a coarser mesh"):
        rigid_tank_liquid("cylinder", (1.0, 3.0), 2.0, n=40)
    assert time.monotonic() - t0 < 1.0
