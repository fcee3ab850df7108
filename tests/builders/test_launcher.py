"""Generic launcher: axial force distribution, assembled model checks, pendulum modes and control."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.builders.axial_loads import axial_force_distribution, booster_axial_forces
from freefree.builders.launcher import LEG_HEIGHT, generic_launcher, stiff_connection
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError
from freefree.modelcheck import check_cb, check_model


# ---- axial force distribution against hand calculations ------------------------------------------------
def test_stick_under_thrust_hand_calculation():
    z = [0.0, 1.0, 2.0, 3.0, 4.0]
    m = [0.0, 20.0, 30.0, 40.0, 50.0]            # no mass on the engine node
    T = 1.0e4
    f = axial_force_distribution(z, m, T, 0.0)
    a = T / 140.0
    assert f.acceleration == pytest.approx(a, rel=1e-14)
    # hand: N_e = a * (mass above element e)
    assert f.compression == pytest.approx(a * np.array([140.0, 120.0, 90.0, 50.0]), rel=1e-12)
    assert f.compression[0] == pytest.approx(T, rel=1e-12)          # = T just above the engine station
    assert f.at(4.0) == pytest.approx(0.0, abs=1e-9 * T)             # free top
    assert f.at(4.5) == 0.0 and f.at(-0.5) == pytest.approx(0.0, abs=1e-9 * T)   # free ends
    for j in (1, 2, 3):                                              # jump at a lumped mass = m a
        assert f.at(z[j] - 0.5) - f.at(z[j] + 0.5) == pytest.approx(m[j] * a, rel=1e-12)
    assert f.inertia_loads.sum() == pytest.approx(-T, rel=1e-14)     # sum of inertia loads = T
    assert f.residual() == pytest.approx(0.0, abs=1e-9 * T)
    # int N dz = m a (z_cg - z_T): alpha = -m a h
    z_cg = np.dot(m, z) / 140.0
    assert f.integral() == pytest.approx(T * z_cg, rel=1e-12)


def test_engine_above_the_bottom_nozzle_hangs_in_tension_and_element_masses():
    z = np.array([0.0, 1.0, 2.0, 3.0])
    m = np.array([10.0, 5.0, 5.0, 20.0])         # nozzle mass 10 kg below the engine station z = 1
    T = 400.0
    f = axial_force_distribution(z, m, T, 1.0)
    a = T / 40.0
    assert f.compression[0] == pytest.approx(-10.0 * a)             # nozzle hangs: tension
    assert f.compression[1] == pytest.approx(T - 10.0 * a - 5.0 * a)   # above the engine node (5 kg on it)
    # per-element masses: split half to each node, N_e = a * mass above the element's midpoint
    mu_l = np.array([6.0, 6.0, 6.0])
    g = axial_force_distribution(z, mu_l, 180.0, 0.0)
    assert g.compression == pytest.approx(10.0 * np.array([15.0, 9.0, 3.0]))
    assert g.integral() == pytest.approx(10.0 * 18.0 * 1.5)        # m a z_cg, uniform stick
    with pytest.raises(InputError, match="not a node"):
        axial_force_distribution(z, m, T, 0.5)
    with pytest.raises(InputError, match="not equilibrated"):
        axial_force_distribution(z, m, T, 0.0, acceleration=2.0 * a)


def test_booster_load_path_and_core_equilibrium():
    zb = np.arange(0.0, 7.0)                       # booster nodes 0..6 m
    mb = np.full(7, 10.0)
    zc = np.arange(0.0, 9.0)                       # core nodes 0..8 m
    mc = np.full(9, 20.0)
    Tc = 1000.0
    a = 30.0
    m_tot = 70.0 * 2 + 180.0
    Tb = (m_tot * a - Tc) / 2
    booster, on_core = booster_axial_forces(zb, mb, Tb, 0.0, (1.0, 5.0), a)
    P = Tb - 70.0 * a
    assert on_core[5.0] == pytest.approx(P) and on_core[1.0] == 0.0
    # between the thrust station and the forward attachment: T_b - (mass below) a; above it (mass above) a
    assert booster.at(2.5) == pytest.approx(Tb - 30.0 * a)
    assert booster.at(5.5) == pytest.approx(10.0 * a)
    assert booster.at(6.5) == pytest.approx(0.0, abs=1e-9 * Tb)
    core = axial_force_distribution(zc, mc, Tc, 0.0, point_forces=[(5.0, 2 * P)], acceleration=a)
    assert core.at(5.5) == pytest.approx(3 * 20.0 * a)
    assert core.at(4.5) == pytest.approx(4 * 20.0 * a - 2 * P)
    assert core.at(-0.5) == pytest.approx(0.0, abs=1e-9 * Tc)
    # split of the net force between the stations
    b2, c2 = booster_axial_forces(zb, mb, Tb, 0.0, (1.0, 5.0), a, forward_fraction=0.25)
    assert c2[1.0] == pytest.approx(0.75 * P) and c2[5.0] == pytest.approx(0.25 * P)
    assert b2.residual() == pytest.approx(0.0, abs=1e-12 * Tb)   # thrust + core reactions = inertia
    assert b2.at(2.5) == pytest.approx(Tb - 30.0 * a - 0.75 * P)
    # all beams together: -sum int N dz = sum T z_T - m a z_cg
    z_cg = (2 * mb @ zb + mc @ zc) / m_tot
    total = 2 * booster.integral() + core.integral()
    assert total == pytest.approx(m_tot * a * z_cg - 0.0, rel=1e-12)


def test_stiff_connection_has_no_rigid_body_residual():
    c = stiff_connection(1, (0, 0, 3.0), 2, (4.6, 0.5, 3.0), (1, 2, 3, 6))
    X = rigid_body_vectors(c.dofs, (1.0, -2.0, 0.5)).toarray()
    assert np.abs(c.stiffness @ X).max() < 1e-6 * 1e10


# ---- the assembled launcher ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def launcher():
    return generic_launcher(fluid_mesh=2)


@pytest.fixture(scope="module")
def erd_model(launcher):
    return prepare(launcher.model, launcher.erd)


def test_model_checks(launcher, erd_model):
    L = launcher
    dry_mass = sum(v for k, v in L.component_masses.items() if k not in L.liquids)
    rep = check_model(L.dry.K, L.dry.M, L.dry.dofs, point=(0, 0, 0), name="launcher dry")
    assert rep["ok"], rep["messages"]
    assert rep["rigid_body_mass"]["mass"] == pytest.approx([dry_mass] * 3, rel=1e-10)
    ff = rep["free_free"]
    assert ff["n_rigid_expected"] == 6 and ff["max_rigid_frequency_hz"] < 1e-4
    assert ff["frequencies_hz"][6] > 1.0
    pc = check_cb(L.payload.cb)
    assert pc["ok"], pc["messages"]
    assert pc["rigid_body_mass"]["mass"] == pytest.approx([L.payload.mass] * 3, rel=1e-10)
    assert pc["rigid_body_mass"]["cg"][2] == pytest.approx(L.payload.cg[2] - 36.0, rel=1e-10)
    # wet model: liquids included, c.g. of all components
    rbm = erd_model.rigid_body_mass
    assert rbm.mass == pytest.approx([L.total_mass] * 3, rel=1e-10)
    assert rbm.cg[2] == pytest.approx(L.info["cg"][2], rel=1e-10)
    assert abs(rbm.cg[0]) < 1e-9 and abs(rbm.cg[1]) < 1e-9
    assert L.total_mass / L.acceleration == pytest.approx(L.total_mass / (4.5 * 9.81))
    assert sum(T for T, _ in L.thrust.values()) == pytest.approx(L.total_mass * 4.5 * 9.81, rel=1e-12)


def test_erd_krr_lateral_rotations_from_axial_forces(launcher, erd_model):
    L = launcher
    exp = L.expected_alpha()
    K = erd_model.stiffness(["dead"])[0].rr
    # -sum int N dz over the beams + the liquids' -m a (z_cg - z_bottom) = sum T z_T - m a z_cg
    assert exp["total"] == pytest.approx(exp["exact_dead_load"], rel=1e-10)
    assert K[3, 3] == pytest.approx(exp["total"], rel=1e-8)
    assert K[4, 4] == pytest.approx(exp["total"], rel=1e-8)
    # order of -sum m_i a h_i (h above the thrust stations at z = 0)
    assert K[3, 3] == pytest.approx(-L.total_mass * L.acceleration * L.info["cg"][2], rel=1e-8)
    off = K.copy()
    off[3, 3] = off[4, 4] = 0.0
    assert np.abs(off).max() < 1e-6 * abs(K[3, 3])
    # no prestress: only the liquids' weight at the tank bottoms is left
    K0 = erd_model.stiffness([])[0].rr
    assert K0[3, 3] == pytest.approx(exp["liquids_only"], rel=1e-8)
    assert K0[4, 4] == pytest.approx(exp["liquids_only"], rel=1e-8)
    # the payload's legs and stick carry their part (legs: a quarter of the payload each)
    assert L.payload.leg_compression * 4 == pytest.approx(
        L.acceleration * (L.payload.mass - 4 * 10.0 * LEG_HEIGHT * 0.5), rel=1e-12)


def test_pendulum_modes_uncontrolled_and_control(launcher, erd_model):
    eig = EigenSettings(n_modes=12, method="dense")
    free = analyse_case(erd_model, CaseSpec(name="dead, no control", prestress=["dead"], control=False), eig)
    unstable = [m for m in free["modes"] if m["type"] == "unstable"]
    assert len(unstable) == 2
    # rigid pendulum about the c.g.: lambda = alpha / I_cg (flexibility lowers it slightly)
    alpha = erd_model.stiffness(["dead"])[0].rr[3, 3]
    I_cg = np.diag(erd_model.rigid_body_mass.inertia_cg)
    for m in unstable:
        frac = m["effective_mass_fraction"]
        j = "4" if frac["4"] > frac["5"] else "5"                   # rotation about x or about y
        assert m["eigenvalue"] < 0
        assert m["eigenvalue"] == pytest.approx(alpha / I_cg[int(j) - 4], rel=0.05)
        assert frac[j] > 0.1 and max(v for k, v in frac.items() if k != j) < 1e-6 * frac[j]
    assert {("4" if m["effective_mass_fraction"]["4"] > m["effective_mass_fraction"]["5"] else "5")
            for m in unstable} == {"4", "5"}
    ctrl = analyse_case(erd_model, CaseSpec(name="dead, control", prestress=["dead"], control=True), eig)
    rigid = [m for m in ctrl["modes"] if m["type"] == "rigid"]
    assert len(rigid) == 6 and not any(m["type"] == "unstable" for m in ctrl["modes"])
    assert ctrl["max_rigid_frequency_hz"] < 1e-5                   # measured about 2e-7 Hz
    ms = np.array(ctrl["control"]["moment_stiffness"])
    assert ms[3, 3] == pytest.approx(-erd_model.stiffness(["dead"])[0].rr[3, 3], rel=0.05)
    # control changes the sloshing modes that shift the liquid's c.g. only slightly
    f_free = [m["frequency_hz"] for m in free["modes"] if m["type"] == "fluid"][:2]
    f_ctrl = [m["frequency_hz"] for m in ctrl["modes"] if m["type"] == "fluid"][:2]
    assert f_ctrl == pytest.approx(f_free, rel=0.05)


def test_interface_force_otm_is_the_sum_of_the_ring_rows_of_the_cb_model(launcher):
    """The payload's lateral interface force, written out by hand: the x rows of the 4 ring grids of the CB
    model, [M_bb M_bq] summed for accelerations and [K_bb K_bq] (+ the reduced dead K^g rows) for
    displacements, placed on the payload's system rows."""
    cb = launcher.payload.cb
    rows = launcher.dry.maps["payload"]
    sel = np.flatnonzero(cb.boundary.component == 1)
    n = launcher.model.dofs.size
    for prestress, K in (((), cb.K), (("dead",), cb.K + cb.extra["dead"])):
        otm = launcher.interface_force_otm(prestress)
        A, D = np.zeros(n), np.zeros(n)
        A[rows] = cb.M[sel].sum(axis=0)
        D[rows] = K[sel].sum(axis=0)
        np.testing.assert_allclose(otm["acceleration"].toarray()[0], A, rtol=1e-12, atol=1e-12 * np.abs(A).max())
        np.testing.assert_allclose(otm["displacement"].toarray()[0], D, rtol=1e-12, atol=1e-12 * np.abs(D).max())
