"""Liquid in a tank riding on the cross-sections of a beam along z (freefree.fluids coupling (2), issue 5)."""
import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp
from scipy.special import jnp_zeros

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare
from freefree.builders.beam3d import beam3d
from freefree.builders.common import StructuralModel
from freefree.errors import InputError
from freefree.fluids import (beam_tank_liquid, merge, rigid_tank_liquid, rotation_gravity_stiffness)

G = 9.81
RHO = 1000.0


def distinct(values, tol=2e-3):
    out = []
    for v in values:
        if not out or abs(v - out[-1]) > tol * abs(v):
            out.append(v)
    return np.array(out)


def stick(z, E, I=1e-4, mu=10.0, xy=(0.0, 0.0)):
    nodes = np.column_stack([np.full(len(z), xy[0]), np.full(len(z), xy[1]), z])
    return beam3d(nodes=nodes, E=E, G=0.4 * E, A=1e-2, Iy=I, Iz=I, J=2 * I, mass_per_length=mu)


def clamped_system(structure, liquids, clamp_grid=1):
    merged = merge(structure, liquids)
    M, K = merged.mass.toarray(), merged.stiffness.toarray()
    keep = np.flatnonzero(merged.dofs.grid != clamp_grid)
    return merged, keep, M[np.ix_(keep, keep)], K[np.ix_(keep, keep)]


# ---- the gravity potential of the liquid carried by the beam sections --------------------------------------
def exact_section_potential(lq, w):
    """rho g int_{phi(Omega0)} (z - z0) dV of the rest liquid (box) mapped by the exact section motion
    phi(x0) = x0 + a(z) + (expm(theta(z) x) - I) r, by quadrature: det grad phi = (R e_z).(e_z + a' + R' r)."""
    a_, b_ = lq.dims[0], lq.dims[1]
    span, z_b, z0 = lq.span, lq.z_bottom, lq.z_bottom + lq.fill_height
    gx, gw = np.polynomial.legendre.leggauss(6)
    X = lq.position[0] + gx * a_ / 2 - span.axis_xy[0]
    Y = lq.position[1] + gx * b_ / 2 - span.axis_xy[1]
    Wxy = np.outer(gw, gw) * a_ * b_ / 4
    r = np.stack([np.repeat(X, 6), np.tile(Y, 6), np.zeros(36)], axis=1)        # (36, 3)
    skew = lambda t: np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    total = 0.0
    bp = span.breakpoints(z_b, z0)
    for z1, z2 in zip(bp[:-1], bp[1:]):
        zq = 0.5 * (z1 + z2) + 0.5 * (z2 - z1) * gx
        q, dq = span.rows(zq)
        for k, zk in enumerate(zq):
            a, th = q[k, :3] @ w, q[k, 3:] @ w
            da, dth = dq[k, :3] @ w, dq[k, 3:] @ w
            R = la.expm(skew(th))
            d = 1e-4
            dR = (la.expm(skew(th + d * dth)) - la.expm(skew(th - d * dth))) / (2 * d)
            phi_z = zk + a[2] + (r @ (R - np.eye(3)).T)[:, 2]
            det = (np.array([0, 0, 1.0]) + da + r @ dR.T) @ R[:, 2]
            total += 0.5 * (z2 - z1) * gw[k] * np.sum(Wxy.ravel() * (phi_z - z0) * det)
    return RHO * G * total


def test_wall_gravity_stiffness_is_the_hessian_of_the_exact_section_potential():
    """Finite differences of the exact potential of the liquid carried along by bending, stretching and
    twisting beam sections (tank off the beam axis, ends inside elements) give K_phi."""
    beam = stick(np.array([0.0, 0.13, 0.25, 0.42, 0.6]), 1e11, xy=(0.01, -0.02))
    lq = beam_tank_liquid("box", (0.2, 0.3, 0.3), 0.25, RHO, G, beam.dofs, z_bottom=0.07, axis_xy=(0.05, 0.03), n=2)
    assert [gr for gr, _ in lq.w_set[::6]] == [1, 2, 3, 4]
    rng = np.random.default_rng(3)
    W = rng.standard_normal((lq.span.nw, 3))
    W[np.isin(np.arange(lq.span.nw) % 6, [3, 4, 5])] *= 4.0             # rotations ~ 1/l
    eps = 1e-4
    V = lambda w: exact_section_potential(lq, w)
    K = lq.wall_gravity_stiffness
    scale = lq.liquid_mass * G * lq.fill_height * np.abs(W).max() ** 2
    for i in range(3):
        for j in range(i, 3):
            def mixed(e):
                a, b = e * W[:, i], e * W[:, j]
                return (V(a + b) - V(a - b) - V(b - a) + V(-a - b)) / (4 * e * e)
            fd = (4 * mixed(eps) - mixed(2 * eps)) / 3                   # Richardson: O(eps^4)
            assert fd == pytest.approx(W[:, i] @ K @ W[:, j], abs=1e-6 * scale), (i, j)


# ---- rigid beam motion: the rigid-tank liquid exactly ---------------------------------------------------
@pytest.mark.parametrize("shape, dims, axis", [("box", (0.2, 0.3, 0.25), (0.04, 0.03)),
                                               ("cylinder", (0.1, 0.2), None)])
def test_rigid_beam_motion_is_the_rigid_tank_and_mass_is_conserved(shape, dims, axis):
    beam = stick(np.linspace(0, 0.5, 6), 1e11, xy=(0.01, -0.02))
    lq = beam_tank_liquid(shape, dims, 0.18, RHO, G, beam.dofs, z_bottom=0.13, axis_xy=axis, n=4)
    rigid = rigid_tank_liquid(shape, dims, 0.18, RHO, G, position=lq.position, n=4, grid_position=lq.grid_position)
    nw, F = len(lq.w_set), lq.dofs.size
    T = np.zeros((nw + F, 6 + F))
    T[:nw, :6] = lq._rigid(lq.grid_position)[:nw]                          # beam nodes moving with the grid
    T[nw:, 6:] = np.eye(F)
    np.testing.assert_allclose(T.T @ lq.mass @ T, rigid.mass, atol=1e-12 * np.abs(rigid.mass).max())
    np.testing.assert_allclose(T.T @ lq.stiffness @ T, rigid.stiffness, atol=1e-12 * np.abs(rigid.stiffness).max())
    # (b) mass conservation: rigid-body mass rho V and the c.g., about an arbitrary point
    volume = (dims[0] * dims[1] if shape == "box" else np.pi * dims[0] ** 2) * 0.18
    m = RHO * volume
    assert lq.liquid_mass == pytest.approx(m, rel=1e-14)
    p = np.array([0.3, -0.1, -0.2])
    X = lq._rigid(p)
    rbm = X.T @ lq.mass @ X
    np.testing.assert_allclose(np.diag(rbm)[:3], m, rtol=1e-12)
    cg = p + np.array([rbm[1, 5], -rbm[0, 5], rbm[0, 4]]) / m
    np.testing.assert_allclose(cg, lq.position + [0, 0, 0.09], atol=1e-12)
    np.testing.assert_allclose(lq.cg, cg, atol=1e-12)
    summary = lq.summary()
    assert summary["beam_grids"] == [2, 3, 4, 5] and summary["mass"] == pytest.approx(m)
    # residual moments of a rigid rotation: about the axis point at the tank bottom
    np.testing.assert_allclose(X.T @ lq.stiffness @ X, rotation_gravity_stiffness(m, G, lq.cg - lq.grid_position),
                               atol=1e-9 * m * G * 0.09)


# ---- (a) a stiff free-free beam equals the rigid tank on one grid ------------------------------------------
def erd_results(structure, liquid, p0, cset, solve=True):
    merged = merge(structure, liquid, erd_point=p0)
    em = prepare(merged.to_model(), ErdSettings(p0, (1, 2, 3, 4, 5, 6), cset))
    if not solve:
        return em
    eig = EigenSettings(n_modes=14, method="dense")
    return em, [analyse_case(em, CaseSpec(control=c), eig) for c in (False, True)]


def test_stiff_free_free_beam_gives_the_rigid_tank_results():
    z = np.linspace(0.0, 0.5, 6)
    beam = stick(z, 1e11)
    kw = dict(n=6)
    lq = beam_tank_liquid("box", (0.2, 0.3, 0.25), 0.2, RHO, G, beam.dofs, z_bottom=0.1, **kw)
    rigid = rigid_tank_liquid("box", (0.2, 0.3, 0.25), 0.2, RHO, G, position=(0, 0, 0.1), grid=2, **kw)
    p0 = (0.0, 0.0, 0.0)
    cset = [(1, c) for c in range(1, 7)]
    em_b, (free_b, ctrl_b) = erd_results(beam, lq, p0, cset)
    em_r, (free_r, ctrl_r) = erd_results(beam, rigid, p0, cset)
    m, h = lq.liquid_mass, 0.2                                         # c.g. at z = 0.2 above the ERD point
    # K_rr of the liquid (X'K_beam X = 0 up to the round-off of a stiff beam, ~1e-8 relative here)
    massive = StructuralModel(beam.dofs, beam.mass, sp.csr_matrix(beam.stiffness.shape))
    for liquid in (lq, rigid):
        K = erd_results(massive, liquid, p0, cset, solve=False).stiffness([])[0].rr
        expected = np.diag([0, 0, 0, -m * G * h, -m * G * h, 0])
        assert K[3, 3] == pytest.approx(-m * G * h, rel=1e-9)
        np.testing.assert_allclose(K, expected, rtol=0, atol=1e-9 * m * G * h)
    for em in (em_b, em_r):
        np.testing.assert_allclose(em.stiffness([])[0].rr, expected, rtol=0, atol=1e-5 * m * G * h)   # round-off
    lam = lambda res: np.array([md["eigenvalue"] for md in res["modes"]])
    for b, r in ((free_b, free_r), (ctrl_b, ctrl_r)):
        lb, lr = lam(b), lam(r)
        big = np.abs(lr) > 1e-3
        np.testing.assert_allclose(lb[big], lr[big], rtol=1e-6)
        assert np.all(np.abs(lb[~big]) < 1e-3)
    assert np.sum(lam(free_b) < -1.0) == 2                               # the two pendulum modes
    assert sum(md["type"] == "rigid" for md in ctrl_b["modes"]) == 6
    assert ctrl_b["max_rigid_frequency_hz"] < 1e-4
    assert all(md["type"] == "fluid" for md in ctrl_b["modes"][6:])


# ---- (c) clamped stiff beam: closed-form sloshing ---------------------------------------------------------
def test_clamped_stiff_beam_gives_closed_form_sloshing():
    R, h = 0.1, 0.15
    beam = stick(np.linspace(0.0, 0.4, 5), 1e11)
    lq = beam_tank_liquid("cylinder", (R, 0.2), h, RHO, G, beam.dofs, z_bottom=0.15)      # default mesh
    _, _, M, K = clamped_system(beam, lq)
    lam = la.eigh(K, M, eigvals_only=True)
    xi = np.sort(np.concatenate([jnp_zeros(m, 2) for m in (1, 2, 3)] + [[3.8317060]]))
    exact = G * xi / R * np.tanh(xi * h / R)
    err = distinct(lam[lam > 0])[:3] / exact[:3] - 1
    assert np.all(np.abs(err) < 0.01), err
    # the same as the rigid tank held fixed (w = 0)
    rigid = rigid_tank_liquid("cylinder", (R, 0.2), h, RHO, G, position=(0, 0, 0.15))
    lam_r = la.eigh(rigid.stiffness[6:, 6:], rigid.mass[6:, 6:], eigvals_only=True)
    np.testing.assert_allclose(lam[:10], lam_r[:10], rtol=1e-5)      # the beam's compliance: < 4e-6


# ---- (d) a flexible beam --------------------------------------------------------------------------------
def test_flexible_beam_bending_and_sloshing_effective_mass():
    """Cantilever stick 2 m, tank R = 0.15 m filled 0.6 m from z = 1 m. The liquid's added mass and gravity
    lower the first bending frequency; the low sloshing mode carries less lateral effective mass than the
    liquid (the spring-mass analog's m1 for a rigid tank); effective masses add up to the total mass."""
    R, h = 0.15, 0.6
    z = np.linspace(0.0, 2.0, 11)
    beam = stick(z, 7e10, I=3.3e-6, mu=20.0)
    lq = beam_tank_liquid("cylinder", (R, 0.8), h, RHO, G, beam.dofs, z_bottom=1.0, n=5)
    merged, keep, M, K = clamped_system(beam, lq)
    lam, V = la.eigh(K, M)
    dofs = merged.dofs
    Xx = ((dofs.component == 1) & (dofs.grid < 1000)).astype(float)[keep]
    L = V.T @ M @ Xx
    meff = L ** 2
    total = Xx @ M @ Xx
    m_liq = lq.liquid_mass
    assert total == pytest.approx(20.0 * 2.0 * 10.5 / 11 * 1.0 + m_liq, rel=0.05)
    assert meff.sum() == pytest.approx(total, rel=1e-8)                     # completeness of the modes
    # beam alone
    Mb, Kb = beam.mass.toarray()[6:, 6:], beam.stiffness.toarray()[6:, 6:]
    lam_b, Vb = la.eigh(Kb, Mb)
    Xb = (beam.dofs.component[6:] == 1).astype(float)
    meff_b = (Vb.T @ Mb @ Xb) ** 2
    f_beam = np.sqrt(lam_b[np.argmax(meff_b)]) / (2 * np.pi)               # first bending in x
    lateral = np.flatnonzero(meff > 1e-3 * total)
    slosh, bend = lateral[0], lateral[np.argmax(meff[lateral])]
    f_slosh = np.sqrt(lam[slosh]) / (2 * np.pi)
    f_bend = np.sqrt(lam[bend]) / (2 * np.pi)
    xi = jnp_zeros(1, 1)[0]
    f_rigid_tank = np.sqrt(G * xi / R * np.tanh(xi * h / R)) / (2 * np.pi)
    m1 = m_liq * 2 * np.tanh(xi * h / R) / (xi * (xi ** 2 - 1) * h / R)
    assert slosh < bend and f_slosh == pytest.approx(f_rigid_tank, rel=0.01)
    # Rayleigh: holding the tank's nodes (w = 0, the rigid tank held fixed) can only raise the lowest mode
    rigid = rigid_tank_liquid("cylinder", (R, 0.8), h, RHO, G, position=(0, 0, 1.0), n=5)
    lam_held = la.eigh(rigid.stiffness[6:, 6:], rigid.mass[6:, 6:], eigvals_only=True)
    assert lam[0] < lam_held[0] and lam[slosh] == pytest.approx(lam[0], rel=1e-9)
    assert f_bend < f_beam                                                   # added mass (and gravity)
    assert 0 < meff[slosh] < m_liq and meff[slosh] < 1.5 * m1
    assert meff[bend] < total - meff[slosh]


# ---- two tanks on one beam (LOX above LH2) --------------------------------------------------------------------
def test_two_tanks_on_one_beam_free_free_controlled():
    z = np.linspace(0.0, 3.0, 7)
    beam = stick(z, 7e10, I=1e-4, mu=20.0)
    lh2 = beam_tank_liquid("cylinder", (0.3, 1.0), 0.8, 71.0, 4.5 * G, beam.dofs, z_bottom=0.5, n=3,
                           first_grid=1001)
    lox = beam_tank_liquid("cylinder", (0.3, 1.0), 0.6, 1141.0, 4.5 * G, beam.dofs, z_bottom=1.5, n=3,
                           first_grid=2001)
    p0 = (0.0, 0.0, 0.0)
    merged = merge(beam, [lh2, lox], erd_point=p0)
    assert len(merged.wet_set) == len(set(map(tuple, merged.wet_set)))     # the shared node once
    assert set(lh2.w_set) & set(lox.w_set)
    em = prepare(merged.to_model(), ErdSettings(p0, (1, 2, 3, 4, 5, 6), [(1, c) for c in (1, 2, 3)] +
                                                [(7, c) for c in (1, 2, 6)]))
    K = em.stiffness([])[0].rr
    alpha = -4.5 * G * (lh2.liquid_mass * lh2.cg[2] + lox.liquid_mass * lox.cg[2])
    assert K[3, 3] == pytest.approx(alpha, rel=1e-9) and K[4, 4] == pytest.approx(alpha, rel=1e-9)
    res = analyse_case(em, CaseSpec(control=True), EigenSettings(n_modes=10))
    assert sum(md["type"] == "rigid" for md in res["modes"]) == 6
    assert res["max_rigid_frequency_hz"] < 1e-4


# ---- (e) bad input ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, word", [
    ({"z_bottom": 5.0}, "does not overlap the beam"),
    ({"z_bottom": -0.5}, "does not overlap the beam"),
    ({"z_bottom": 1.9}, "not covered"),
    ({"fill_height": 0.5}, "fill_height"),
    ({"rho": -1000.0}, "rho"),
    ({"g": -9.81}, r"g \(gravity\)"),
    ({"beam_dofs": None}, "beam_dofs"),
    ({"first_grid": 3}, "first_grid"),
])
def test_bad_input_names_the_part(kwargs, word):
    beam = stick(np.linspace(0.0, 2.0, 5), 7e10)
    args = dict(shape="box", dims=(0.2, 0.2, 0.3), fill_height=0.2, rho=RHO, g=G, beam_dofs=beam.dofs,
                z_bottom=0.5, n=2)
    args.update(kwargs)
    with pytest.raises(InputError, match="beam_tank_liquid: .*" + word):
        beam_tank_liquid(**args)


def test_beam_not_along_z_is_refused():
    nodes = np.column_stack([np.linspace(0, 2, 5), np.zeros(5), np.linspace(0, 0.4, 5)])
    beam = beam3d(nodes=nodes, E=7e10, G=3e10, A=1e-2, Iy=1e-4, Iz=1e-4, J=2e-4, mass_per_length=10.0)
    with pytest.raises(InputError, match="not straight along z"):
        beam_tank_liquid("box", (0.2, 0.2, 0.3), 0.2, RHO, G, beam.dofs, z_bottom=0.05, n=2)


def test_merge_refuses_a_beam_elsewhere():
    beam = stick(np.linspace(0.0, 2.0, 5), 7e10)
    lq = beam_tank_liquid("box", (0.2, 0.2, 0.3), 0.2, RHO, G, beam.dofs, z_bottom=0.5, n=2)
    moved = stick(np.linspace(0.0, 2.0, 5), 7e10, xy=(0.1, 0.0))
    with pytest.raises(InputError, match="beam grid 2"):
        merge(moved, lq)


def test_the_section_gravity_stiffness_of_many_beam_nodes_is_built_element_by_element():
    """K_phi on a beam of 300 nodes in the tank: each quadrature point's Hessian is built on its element's 12
    columns only (it cost (6 S)^2 per point: 3.7 s at 100 nodes, 0.11 s now, the same sums), so the matrix
    couples neighbouring nodes only; its values are checked against the rigid-motion closed form above."""
    import time
    import numpy as np
    from freefree.dofsets import DofTable
    from freefree.fluids.beam_tank import beam_tank_liquid

    def tank(S):
        z = np.linspace(0.0, 1.0, S)
        xyz = np.repeat(np.column_stack([np.zeros(S), np.zeros(S), z]), 6, axis=0)
        dofs = DofTable(np.repeat(np.arange(1, S + 1), 6), np.tile(np.arange(1, 7), S), xyz)
        return beam_tank_liquid("box", (0.2, 0.2, 1.0), 1.0, rho=1000.0, g=9.81, n=2, beam_dofs=dofs, z_bottom=0.0)
    t0 = time.monotonic()
    K = tank(300).wall_gravity_stiffness
    assert time.monotonic() - t0 < 20.0 and K.shape == (1800, 1800)
    assert np.count_nonzero(K[:12, 24:]) == 0                  # nodes two elements apart do not couple
    K30 = tank(30).wall_gravity_stiffness
    assert np.allclose(K30, K30.T) and np.abs(K30).max() > 0
