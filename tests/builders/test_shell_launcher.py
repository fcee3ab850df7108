"""The shell-tank launcher: its mass and c.g. against the sum of its parts in closed form, rigid motions of the
elastic and liquid stiffness, the exact dead-load pendulum term, the ullage pressure's follower prestress and
the tanks' membrane state against the section cut."""
import numpy as np
import pytest

from freefree.builders import shell_launcher as S
from freefree.builders.launcher import (BOOSTER_NOSE, BOOSTER_NOZZLE, CORE_ENGINE, EQUIPMENT_BAY, MU_BOOSTER, MU_UPPER,
                                        UPPER_STAGE)
from freefree.builders.shell_kg import resultants_in_basic
from freefree.builders.shell_tank import ClosedTank, closed_tank_mesh, closed_tank_prestress, tank_rigid_mass
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError
from freefree.fluids import liquid_wall_points

A = 4.5 * 9.81
NT = 16                                                   # sectors of the default mesh (fluid_mesh = 2)


@pytest.fixture(scope="module")
def launcher():
    return S.shell_launcher()


def polygon(tank: ClosedTank):
    """(vertex radius, facet distance from the axis, perimeter, area) of the 16-gon of area pi R^2."""
    Rw = tank.radius * np.sqrt(2 * np.pi / (NT * np.sin(2 * np.pi / NT)))
    return Rw, Rw * np.cos(np.pi / NT), 2 * NT * Rw * np.sin(np.pi / NT), NT / 2 * Rw ** 2 * np.sin(2 * np.pi / NT)


def closed_form_parts():
    """(mass, z_cg) of every part from the module's inputs: beams as uniform segments, lumped masses, tank walls
    (perimeter x height x rho t), bulkheads (pi R^2 x rho t, at the tank's ends), liquids (rho pi R^2 h at half
    the fill), boosters, payload (tube, masses, four struts)."""
    parts = [(400.0 * 2, 1.0), (600.0 * 1, 20.5), (300.0 * 3, 28.5), (MU_UPPER * 6, 33.0),
             (CORE_ENGINE[0], 0.0), (UPPER_STAGE[1][0], UPPER_STAGE[0]), (EQUIPMENT_BAY[1][0], EQUIPMENT_BAY[0])]
    for tank in (S.LH2_TANK, S.LOX_TANK):
        _, _, perimeter, area = polygon(tank)
        zb, H = tank.z_bottom, tank.height
        parts.append((perimeter * H * tank.wall.rho * tank.wall.t, zb + H / 2))
        parts += [(np.pi * tank.radius ** 2 * tank.bulkhead.rho * tank.bulkhead.t, z) for z in (zb, zb + H)]
        parts.append((tank.liquid_density * np.pi * tank.radius ** 2 * tank.fill, zb + tank.fill / 2))
    for _ in range(2):
        parts += [(MU_BOOSTER * 30.0, 15.0), (BOOSTER_NOZZLE[0], 0.0), (BOOSTER_NOSE[0], 30.0)]
    d = S.SHELL_PAYLOAD
    top = 36.0 + d.leg_height
    parts += [(d.mu * d.length, top + d.length / 2), *[(v[0], top + h) for h, v in d.masses.items()]]
    parts += [(4 * d.leg["mu"] * d.leg_height, 36.0 + d.leg_height / 2)]
    m = np.array([p[0] for p in parts])
    return float(m.sum()), float(m @ np.array([p[1] for p in parts]) / m.sum())


def test_mass_and_cg_are_the_sum_of_the_parts(launcher):
    """X'MX of the assembled wet launcher (liquids' potential-flow mass, the payload's CB model): its mass and
    c.g. equal the closed-form sum of the parts (the polygon's area is pi R^2, so the liquid masses are exact)."""
    m, z_cg = closed_form_parts()
    X = rigid_body_vectors(launcher.model.dofs, (0.0, 0.0, 0.0)).toarray()
    mrr = X.T @ (launcher.model.mass @ X)
    np.testing.assert_allclose(np.diag(mrr)[:3], m, rtol=1e-12)
    assert mrr[0, 4] / m == pytest.approx(z_cg, rel=1e-12)                      # (X'MX)[x, theta_y] = m z_cg
    assert abs(mrr[1, 5]) < 1e-9 * m and abs(mrr[2, 3]) < 1e-9 * m               # on the axis
    assert launcher.total_mass == pytest.approx(m, rel=1e-12) and launcher.cg[2] == pytest.approx(z_cg, rel=1e-12)


def test_rigid_motions_of_the_elastic_and_the_liquid_stiffness(launcher):
    """K X = 0 for the dry structure (shells, beams, arms, payload CB); with the liquids only the lateral
    rotations keep a moment, X'KX = -sum m_l a h_l (each liquid's weight on its bottom bulkhead, about it;
    the wall K^g_dead carries the rest of its lever arm) and the roll alike; the translations stay free."""
    X = rigid_body_vectors(launcher.dry.dofs, (0.0, 0.0, 0.0)).toarray()
    K = launcher.dry.K
    assert np.abs(K @ X).max() < 1e-9 * abs(K).max()
    Xw = rigid_body_vectors(launcher.model.dofs, (0.0, 0.0, 0.0)).toarray()
    Kw = launcher.model.stiffness
    assert np.abs(Kw @ Xw[:, :3]).max() < 1e-9 * abs(Kw).max()
    alpha = -sum(t.liquid_density * np.pi * t.radius ** 2 * t.fill * A * t.fill for t in (S.LH2_TANK, S.LOX_TANK))
    krr = Xw.T @ (Kw @ Xw)
    np.testing.assert_allclose(np.diag(krr)[3:], alpha, rtol=1e-8)                       # measured 2.5e-9
    assert np.abs(krr - np.diag(np.diag(krr))).max() < 1e-9 * abs(alpha)


def test_dead_load_pendulum_term_is_exact(launcher):
    """X'(K + K^g_dead)X about the engine (all thrust at z = 0) = -m a z_cg with the closed-form mass and c.g.
    (docs/method.md section 6): the beams' -int N dz, the walls' K^g of their through load, inertia and
    hydrostatic hoop tension, and the liquids' gravity stiffness make it up together (liquids merged without
    erd_point); nothing about the roll axis."""
    m, z_cg = closed_form_parts()
    X = rigid_body_vectors(launcher.model.dofs, (0.0, 0.0, 0.0)).toarray()
    krr = X.T @ ((launcher.model.stiffness + launcher.model.geometric_stiffness["dead"]) @ X)
    np.testing.assert_allclose(krr[3, 3], -m * A * z_cg, rtol=1e-8)                   # measured 9e-10
    np.testing.assert_allclose(krr[4, 4], -m * A * z_cg, rtol=1e-8)
    assert abs(krr[5, 5]) < 1e-9 * m * A * z_cg
    assert launcher.exact_dead_load_alpha() == pytest.approx(-m * A * z_cg, rel=1e-12)
    assert launcher.info["booster_thrust"] == pytest.approx((m * A - 1.35e6) / 2, rel=1e-12)


def test_pressurised_closed_tanks_are_a_self_equilibrated_follower_prestress(launcher):
    """The ullage pressure's K^g_follower + K^cor on the closed tanks: X'(K^g + K^cor)X = 0 (measured 1.1e-13
    of p0 V) and K^cor symmetric (closed surfaces). The residual forces (K^g + K^cor) X_theta are the flat
    bulkheads' transverse shear (membrane-only K^g; README): 1.23 times max |K^g X_theta| at the bulkhead
    rings, below 2 % (LH2, measured 1.4 %) and 4 % (LOX, 3.2 %) on the wall more than 0.6 m from them."""
    model = launcher.model
    X = rigid_body_vectors(model.dofs, (0.0, 0.0, 0.0)).toarray()
    KG, Kc = model.geometric_stiffness["follower"], model.follower_correction
    pV = sum(t.ullage_pressure * np.pi * t.radius ** 2 * t.height for t in (S.LH2_TANK, S.LOX_TANK))
    assert np.abs(X.T @ ((KG + Kc) @ X)).max() < 1e-12 * pV
    assert abs(Kc - Kc.T).max() < 1e-12 * abs(Kc).max()
    R, ref = (KG + Kc) @ X[:, 3:], np.abs(KG @ X[:, 3:]).max()
    assert 1.0 < np.abs(R).max() / ref < 1.5
    for name, bound in (("LH2", 0.02), ("LOX", 0.04)):
        mesh, tank = launcher.tanks[name], launcher.tanks[name].tank
        z = mesh.nodes[:, 2]
        inner = (z > tank.z_bottom + 0.6 + 1e-9) & (z < tank.z_bottom + tank.height - 0.6 - 1e-9)
        rows = model.dofs.indices([(int(g), c) for g in mesh.grids[inner] for c in (1, 2, 3)])
        assert np.abs(R[rows]).max() < bound * ref


def test_tank_membrane_resultants_are_the_section_cut(launcher):
    """Mid-height of each tank's wall: the ullage pressure gives the closed cylinder's N_tt = p0 r (r the
    facets' distance from the axis) and N_zz = p0 pi R^2 / perimeter; the dead load gives
    N_zz = -(N_top + a m_wall_above) / perimeter (the structure above and the wall above at n g; the liquid's
    weight goes from the bottom bulkhead to the bottom ring) and N_tt = p r with p = rho_l a (h_fill - z). The
    hoop resultants come within 1 % (ullage) and 1.8 % of the largest p r (hydrostatic) more than 0.6 m from
    the bulkheads, whose bending at the junction this mesh resolves only so far."""
    for name, tank in (("LH2", S.LH2_TANK), ("LOX", S.LOX_TANK)):
        mesh, pre = launcher.tanks[name], launcher.prestress[name]
        _, r, perimeter, area = polygon(tank)
        wall = np.arange(len(mesh.wall_quads))
        zc = mesh.nodes[mesh.wall_quads, 2].mean(axis=1)
        H, zb = tank.height, tank.z_bottom
        row = wall[np.argsort(np.abs(zc - (zb + 0.5 * tank.fill)))[:NT]]          # a wet row below the fill
        top = wall[np.argsort(np.abs(zc - (zb + 0.5 * (H - 0.6 + tank.fill))))[:NT]]   # a dry row above it
        Nf = resultants_in_basic(mesh.shell_meshes()[0], pre.follower.resultants[wall])[:, :, 2, 2].mean(axis=1)
        np.testing.assert_allclose(Nf[top], tank.ullage_pressure * area / perimeter, rtol=2e-3)
        np.testing.assert_allclose(pre.follower.resultants[top, :, 0].mean(axis=1), tank.ullage_pressure * r,
                                   rtol=1e-2)                   # the bulkheads' bending: LH2 0.4 %, LOX 0.4 %
        Nd = resultants_in_basic(mesh.shell_meshes()[0], pre.dead.resultants[wall])[:, :, 2, 2].mean(axis=1)
        for sel in (row, top):
            z = zc[sel].mean()
            m_above = tank.wall.rho * tank.wall.t * perimeter * (zb + H - z) + \
                tank.bulkhead.rho * tank.bulkhead.t * area
            np.testing.assert_allclose(Nd[sel], -(pre.info["top_force"] + A * m_above) / perimeter, rtol=5e-3)
        p = tank.liquid_density * A * (zb + tank.fill - zc[row])
        np.testing.assert_allclose(pre.dead.resultants[row, :, 0].mean(axis=1), p * r, rtol=0,  # measured 1.8 %
                                   atol=2.5e-2 * tank.liquid_density * A * tank.fill * r)


def test_tank_mesh_holds_the_liquids_wall_points_and_refuses_a_bad_fill():
    tank = ClosedTank("t", z_bottom=1.0, height=3.0, fill=1.2, liquid_density=1000.0, ullage_pressure=1e5)
    mesh = closed_tank_mesh(tank, n=3)
    pts = liquid_wall_points("cylinder", (1.0, 3.0), 1.2, 3, position=(0.0, 0.0, 1.0))
    d = np.linalg.norm(pts[:, None, :] - mesh.nodes[None, :, :], axis=2).min(axis=1)
    assert d.max() < 1e-9 and mesh.n_sectors == 16 and mesh.nodes[:, 2].max() == pytest.approx(4.0)
    pre = closed_tank_prestress(mesh, A, top_force=1e5)
    m_structure = tank_rigid_mass(pre.model)[0]
    assert pre.info["bottom_thrust"] == pytest.approx(1e5 + A * (1000.0 * np.pi * 1.2 + m_structure), rel=1e-9)
    with pytest.raises(InputError, match="fill height"):
        closed_tank_mesh(ClosedTank("t", 0.0, 3.0, 3.5, 1000.0, 0.0))


def test_in_phase_booster_forces_leave_the_payload_fx_zero(launcher):
    """The booster-oscillation load of the example is the out-of-phase pair (one booster top pushed away from
    the core while the other is pulled in: the same +x force on both); the in-phase pair (both outward) is
    symmetric about the y-z plane, as the vehicle is, and gives no payload Fx (direct solve, 2 % structural
    damping, two frequencies of the band)."""
    from freefree import frf
    from freefree.analysis import prepare
    em = prepare(launcher.model, launcher.erd)
    n = launcher.model.dofs.size
    rows = [launcher.model.dofs.index(g, 1) for g in launcher.booster_tops]
    rec = frf.recovery([frf.otm_output("Fx", launcher.interface_force_otm(), n, unit="N/N")], em.X, em.m_rows)
    K = em.stiffness([])[0]
    fx = {}
    for name, amplitudes in (("out of phase", [1.0, 1.0]), ("in phase", [1.0, -1.0])):
        F = frf.erd_load(em.X, em.m_rows, n, rows, amplitudes)
        fx[name] = frf.direct_response(K, em.M, F, np.array([31.0, 42.0]), rec, structural_g=0.02)[0][0][0]
    assert np.abs(fx["out of phase"]).min() > 0.1
    assert np.abs(fx["in phase"]).max() < 1e-8 * np.abs(fx["out of phase"]).max()
