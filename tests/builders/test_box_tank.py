"""The paper's box tank with flexible 1 mm aluminium walls (shell quads, coupling (3)) against the same tank
with rigid walls (coupling (1)), docs/method.md section 8's K_rr, and physics checks (issue 5)."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare
from freefree.builders.box_tank import A, B, FILL, G, RHO_WATER, flexible_box_tank, rigid_box_tank
from freefree.fluids import merge

EIG = EigenSettings(n_modes=70)


@pytest.fixture(scope="module")
def tanks():
    out = {}
    for name, tank in (("rigid", rigid_box_tank(n=6)), ("flexible", flexible_box_tank(n=6))):
        em = prepare(tank.model, tank.erd)
        eig = EigenSettings(n_modes=min(EIG.n_modes, em.M.shape[0]))
        out[name] = (tank, em, analyse_case(em, CaseSpec("free", [], False), eig),
                     analyse_case(em, CaseSpec("control", [], True), eig))
    return out


def fluid_freqs(result, n=10):
    return np.array([m["frequency_hz"] for m in result["modes"] if m["type"] == "fluid"][:n])


def test_uncontrolled_krr_is_the_published_diagonal(tanks):
    for name in ("rigid", "flexible"):
        _, em, _, _ = tanks[name]
        krr = em.stiffness([])[0].rr
        np.testing.assert_allclose(np.diag(krr), [0, 0, 0, -7.848, -7.848, 0], atol=1e-4)  # shell round-off
        assert np.abs(krr - np.diag(np.diag(krr))).max() < 1e-4
    m = RHO_WATER * A * B * FILL
    assert m * G * FILL / 2 == pytest.approx(7.848)


def test_two_pendulum_modes_without_control_six_rigid_with_it(tanks):
    for name in ("rigid", "flexible"):
        _, _, free, ctrl = tanks[name]
        types = [m["type"] for m in free["modes"]]
        assert types.count("unstable") == 2 and types.count("rigid") == 4, (name, types[:8])
        assert [m["type"] for m in ctrl["modes"]].count("rigid") == 6
        assert ctrl["max_rigid_frequency_hz"] < 2e-4
    # the pendulum eigenvalue of the flexible tank is within 0.5 % of the rigid tank's
    lam = [min(m["eigenvalue"] for m in tanks[k][2]["modes"]) for k in ("rigid", "flexible")]
    assert lam[1] == pytest.approx(lam[0], rel=5e-3)


def test_sloshing_with_flexible_walls_is_close_to_rigid_walls_and_wall_modes_appear(tanks):
    f_rigid, f_flex = fluid_freqs(tanks["rigid"][3]), fluid_freqs(tanks["flexible"][3])
    np.testing.assert_allclose(f_flex, f_rigid, rtol=2e-3)        # 1 mm walls are stiff against sloshing
    walls = [m["frequency_hz"] for m in tanks["flexible"][3]["modes"] if m["type"] == "structural"]
    assert walls and walls[0] > 5 * f_flex.max()
    # the wet walls are lower than the dry ones (added mass), same c-set
    tank = tanks["flexible"][0]
    dry = prepare(_dry_model(tank), tank.erd)
    dry_res = analyse_case(dry, CaseSpec("dry", [], True), EigenSettings(n_modes=8))
    assert walls[0] < 0.8 * dry_res["modes"][6]["frequency_hz"]


def _dry_model(tank):
    from freefree.analysis import Model
    s = tank.structure
    return Model(s.dofs, s.mass, s.stiffness)


def test_control_changes_only_the_sloshing_modes_that_move_the_cg_sideways(tanks):
    _, _, free, ctrl = tanks["flexible"]
    fm = [m for m in free["modes"] if m["type"] == "fluid"][:10]
    cm = [m for m in ctrl["modes"] if m["type"] == "fluid"][:10]
    # a sideways shift of the liquid's c.g. couples a mode to the rigid rotations: effective mass about the
    # ERD point in rx, ry (kg m^2)
    lateral = lambda m: m["effective_mass"]["4"] + m["effective_mass"]["5"]     # noqa: E731
    moved = [m for m in fm if lateral(m) > 1e-7]
    still = [m for m in fm if lateral(m) < 1e-8]
    assert moved and still
    cf = np.array([m["frequency_hz"] for m in cm])
    for m in still:                                 # unchanged by control
        assert np.min(np.abs(cf - m["frequency_hz"])) < 1e-6 * m["frequency_hz"]
    for m in moved:                                 # shifted by more than 0.5 %
        assert np.min(np.abs(cf - m["frequency_hz"])) > 5e-3 * m["frequency_hz"]


def test_controlled_modes_do_not_depend_on_the_erd_point():
    tank = flexible_box_tank(n=4)
    ref = analyse_case(prepare(tank.model, tank.erd), CaseSpec("c", [], True), EigenSettings(n_modes=20))
    p1 = (0.03, -0.02, 0.11)
    model = merge(tank.structure, tank.liquid, erd_point=p1).to_model()
    moved = analyse_case(prepare(model, ErdSettings(p1, tank.erd.components, tank.erd.cset)), CaseSpec("c", [], True),
                         EigenSettings(n_modes=20))
    np.testing.assert_allclose([m["frequency_hz"] for m in moved["modes"][6:]],
                               [m["frequency_hz"] for m in ref["modes"][6:]], rtol=1e-7)
    krr = prepare(model, ErdSettings(p1, tank.erd.components, tank.erd.cset)).stiffness([])[0].rr
    h = FILL / 2 - p1[2]
    np.testing.assert_allclose([krr[3, 3], krr[4, 4]], -RHO_WATER * A * B * FILL * G * h, rtol=1e-7)


def test_fluid_energy_fractions_stay_between_zero_and_one(tanks):
    """Every mode's fluid kinetic-energy fraction (f-block over f- plus structure-block energy) is in [0, 1],
    the pendulum modes' included; symmetric sloshing is all fluid, wall modes mostly structure."""
    for name in ("rigid", "flexible"):
        for result in tanks[name][2:]:
            fr = np.array([m["fluid_energy_fraction"] for m in result["modes"]])
            assert np.all(fr >= -1e-12) and np.all(fr <= 1 + 1e-12), (name, fr.min(), fr.max())
    ctrl = tanks["flexible"][3]["modes"]
    assert max(m["fluid_energy_fraction"] for m in ctrl if m["type"] == "fluid") > 0.999
    assert all(m["fluid_energy_fraction"] < 0.5 for m in ctrl if m["type"] == "structural")


def test_rigid_tank_converges_to_the_potential_flow_series():
    """The finite-element liquid against the semi-analytical series of the same free-free tank
    (freefree.validation.box_tank_series): the pendulum mode and the first two lateral sloshing modes, without
    and with control, and the liquid's rotational inertia; the error falls about as the mesh size squared."""
    from freefree.validation.box_tank_series import box_tank_lateral_series, lateral_family_hz
    free, ctrl = box_tank_lateral_series(A, B, FILL), box_tank_lateral_series(A, B, FILL, control=True)
    ref = np.concatenate([free.frequencies_hz[[0, 2, 3]], ctrl.frequencies_hz[[2, 3]]])
    errors = {}
    for n in (12, 24):
        tank = rigid_box_tank(n=n)
        em = prepare(tank.model, tank.erd)
        eig = EigenSettings(n_modes=40)
        f = lateral_family_hz(analyse_case(em, CaseSpec("free", [], False), eig)["modes"])
        c = lateral_family_hz(analyse_case(em, CaseSpec("control", [], True), eig)["modes"], n=2)
        errors[n] = np.concatenate([f, c]) / ref - 1
        inertia = tank.liquid.potential_inertia((0, 0, 0))[1, 1]
        assert inertia == pytest.approx(free.liquid_inertia, rel=0.02 if n == 12 else 2e-3)
    assert np.all(errors[24] > 0) and np.all(errors[24] < 6e-3), errors      # the mesh is stiff, as FE is
    assert np.all(errors[24] < 0.4 * errors[12]), errors


def test_the_liquid_reduced_to_a_few_modes_keeps_the_rigid_body_properties_and_the_sloshing():
    """The flexible tank's liquid as a substructure reduced by Craig-Bampton to 2 fixed-interface modes on
    its wet wall DOF: with the missed surface tilts as residual vectors, K_rr (-m g h), the rigid-body mass
    matrix and the first coupled lateral sloshing mode equal the unreduced tank's."""
    from freefree.dofsets import DofTable
    from freefree.fluids import erd_form_stiffness
    from freefree.substructures import ReduceSettings, SubstructureInput, assemble_system
    tank = flexible_box_tank(n=4)
    s, lq = tank.structure, tank.liquid
    wd = s.dofs.subset(lq.check_structure(s.dofs))
    dofs = DofTable(np.concatenate([wd.grid, lq.dofs.grid]), np.concatenate([wd.component, lq.dofs.component]),
                    np.vstack([wd.xyz, lq.dofs.xyz]))
    water = SubstructureInput("water", dofs, lq.stiffness, lq.mass, fluid_set=lq.f_set, n_erd=6,
                              reduce=ReduceSettings(boundary=list(zip(wd.grid.tolist(), wd.component.tolist())),
                                                    n_modes=2),
                              erd_stiffness=erd_form_stiffness(lq, (0, 0, 0), (1, 2, 3, 4, 5, 6)))
    system = assemble_system([SubstructureInput("walls", s.dofs, s.stiffness, s.mass), water])
    assert system.summaries["water"]["cb"]["n_rigid_residual"] >= 2        # the tilts (and rz, on walls)
    em, ref = prepare(system.model, tank.erd), prepare(tank.model, tank.erd)
    np.testing.assert_allclose(em.stiffness([])[0].rr, ref.stiffness([])[0].rr, atol=1e-6)
    np.testing.assert_allclose(em.rigid_body_mass.matrix, ref.rigid_body_mass.matrix, rtol=1e-9, atol=1e-12)
    from freefree.validation.box_tank_series import lateral_family_hz
    first = [lateral_family_hz(analyse_case(e, CaseSpec("c", [], True), EigenSettings(12))["modes"], n=1)[0]
             for e in (em, ref)]                  # the first lateral (c.g.-shifting) sloshing mode
    assert first[0] == pytest.approx(first[1], rel=2e-4)


def test_walls_with_their_hydrostatic_prestress_carry_the_whole_dead_load_krr(tanks):
    """The flexible tank with its walls' membrane prestress in gravity (own weight and hydrostatic pressure,
    held at the bottom) as K^g "dead", the liquid merged without the ERD-form lever term: the uncontrolled
    lateral K_rr is the dead-load value -(m_liq g h_liq + m_wall g z_wall) about the mid-bottom ERD point;
    after control the modes are those of the tank without wall prestress (the prestress acts on the rigid
    rotations), and the uncontrolled pendulum mode is more unstable by the walls' weight."""
    from freefree.builders.box_tank import wall_rigid_body
    tank = flexible_box_tank(n=6, wall_prestress=True)
    em = prepare(tank.model, tank.erd)
    m_wall, cg_wall, _ = wall_rigid_body()
    expected = -(RHO_WATER * A * B * FILL * G * FILL / 2 + m_wall * G * cg_wall[2])
    krr = em.stiffness(["dead"])[0].rr
    np.testing.assert_allclose(np.diag(krr)[3:5], expected, rtol=1e-6)
    assert expected == pytest.approx(-8.775, abs=1e-3)
    eig = EigenSettings(n_modes=16)
    free = analyse_case(em, CaseSpec("free", ["dead"], False), eig)
    ctrl = analyse_case(em, CaseSpec("control", ["dead"], True), eig)
    _, _, free_bare, ctrl_bare = tanks["flexible"]
    # the control moment stiffness grows by the walls' weight term (the free surface's share is the same; the
    # prestressed walls change the condensed K_rm K_mm^-1 K_mr by 0.1 %)
    extra = np.diag(ctrl["control"]["moment_stiffness"]) - np.diag(ctrl_bare["control"]["moment_stiffness"])
    np.testing.assert_allclose(extra[3:5], m_wall * G * cg_wall[2], rtol=2e-3)
    assert ctrl["max_rigid_frequency_hz"] < 2e-4
    elastic = [m["frequency_hz"] for m in ctrl["modes"][6:16]]
    np.testing.assert_allclose(elastic, [m["frequency_hz"] for m in ctrl_bare["modes"][6:16]], rtol=2e-4)
    lam = min(m["eigenvalue"] for m in free["modes"])
    lam_bare = min(m["eigenvalue"] for m in free_bare["modes"])
    assert lam < lam_bare < 0
