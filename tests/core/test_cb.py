"""Craig-Bampton reduction, data recovery, residual vectors, assembly and model checks (issue 6)."""
import numpy as np
import pytest
import scipy.linalg as la

from freefree.builders.beam3d import beam3d
from freefree.assembly import assemble
from freefree.cb import MODAL_GRID_BASE, craig_bampton
from freefree.erd import rigid_body_vectors, unrestrained_rigid_motion
from freefree.errors import InputError
from freefree.factor import available_backends
from freefree.modelcheck import check_cb, check_model, free_free_frequencies

BOUNDARY = [(1, c) for c in range(1, 7)]


def hz(lam):
    lam = np.asarray(lam)
    return np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * np.pi)


def stick(n_el=24, length=10.0, first_grid=1, z0=0.0, compression=0.0):
    nodes = np.column_stack([np.zeros(n_el + 1), np.zeros(n_el + 1), np.linspace(z0, z0 + length, n_el + 1)])
    return beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.01, Iy=2e-4, Iz=3e-4, J=4e-4, mass_per_length=30.0,
                  first_grid=first_grid, compression=compression,
                  lumped_masses={first_grid + n_el: (50.0, 1.0, 2.0, 3.0)})


@pytest.fixture(scope="module")
def beam():
    return stick()


@pytest.fixture(scope="module")
def full_freqs(beam):
    return hz(free_free_frequencies(beam.stiffness.toarray(), beam.mass.toarray(), 40))


def explicit_T(beam, b_rows, cb_psi_phi):
    n = beam.dofs.size
    i_rows = np.setdiff1d(np.arange(n), b_rows)
    T = np.zeros((n, cb_psi_phi.shape[1]))
    T[b_rows, np.arange(b_rows.size)] = 1.0
    T[i_rows] = cb_psi_phi
    return T


# ---- reduction ------------------------------------------------------------------------------------
def test_cb_form_constraint_modes_and_reduced_matrices_equal_TtAT(beam):
    Kg = beam.geometric_stiffness["dead"]
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=12,
                       extra_matrices={"dead": beam.geometric_stiffness["dead"]})
    nb = cb.n_boundary
    assert (nb, cb.n_q, cb.n_modes, cb.n_residual) == (6, 12, 12, 0)
    # CB form: modal mass I, K_bq = 0, K_qq = Omega^2 of the fixed-interface problem
    np.testing.assert_allclose(cb.M[nb:, nb:], np.eye(12), atol=1e-10)
    assert np.max(np.abs(cb.K[:nb, nb:])) < 1e-8 * np.max(np.abs(cb.K))
    b = beam.dofs.indices(BOUNDARY)
    i = np.setdiff1d(np.arange(beam.dofs.size), b)
    Kd, Md = beam.stiffness.toarray(), beam.mass.toarray()
    lam_ref = la.eigh(Kd[np.ix_(i, i)], Md[np.ix_(i, i)], eigvals_only=True)[:12]
    np.testing.assert_allclose(cb.eigenvalues, lam_ref, rtol=1e-9)
    # T from the DTM (all interior rows) gives T'KT, T'MT, T'KgT exactly
    T = explicit_T(beam, b, cb.dtm)
    np.testing.assert_allclose(cb.K, T.T @ Kd @ T, atol=1e-7 * np.abs(cb.K).max())
    np.testing.assert_allclose(cb.M, T.T @ Md @ T, atol=1e-10 * np.abs(cb.M).max())
    Kgd = Kg.toarray()
    np.testing.assert_allclose(cb.extra["dead"], T.T @ Kgd @ T, atol=1e-9 * np.abs(Kgd).max())
    # constraint modes: Psi = -K_ii^-1 K_ib
    Psi = -np.linalg.solve(Kd[np.ix_(i, i)], Kd[np.ix_(i, b)])
    np.testing.assert_allclose(cb.dtm[:, :nb], Psi, atol=1e-9 * np.abs(Psi).max())
    # Guyan stiffness keeps the rigid-body modes of the free substructure: K_bb_red X_b = 0
    Xb = rigid_body_vectors(cb.boundary, [0, 0, 0]).toarray()
    assert np.max(np.abs(cb.K[:nb, :nb] @ Xb)) < 1e-6 * np.abs(cb.K).max()
    # rigid-body mass of the CB model equals that of the full model
    X = rigid_body_vectors(beam.dofs, [0, 0, 0]).toarray()
    np.testing.assert_allclose(Xb.T @ cb.M[:nb, :nb] @ Xb, X.T @ Md @ X, rtol=1e-8, atol=1e-8)


def test_cb_reproduces_full_modes_below_cutoff_to_0p1_percent(beam, full_freqs):
    f_c = 200.0
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, cutoff_hz=2.5 * f_c)
    assert np.all(cb.frequencies_hz <= 2.5 * f_c) and cb.n_modes > 0
    f_cb = hz(free_free_frequencies(cb.K, cb.M, 30))
    flex = (full_freqs > 1e-2) & (full_freqs < f_c)
    k = np.flatnonzero(flex)
    assert k.size >= 8
    err = (f_cb[k] - full_freqs[k]) / full_freqs[k]
    assert np.max(np.abs(err)) < 1e-3, err
    assert np.all(err > -1e-9)           # Rayleigh-Ritz: upper bounds


def test_cb_converges_monotonically_as_modes_are_added(beam, full_freqs):
    k = np.flatnonzero((full_freqs > 1e-2) & (full_freqs < 150.0))
    errors = []
    for n_modes in (8, 12, 16, 24, 40):
        cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=n_modes)
        f_cb = hz(free_free_frequencies(cb.K, cb.M, 30))
        errors.append(np.max((f_cb[k] - full_freqs[k]) / full_freqs[k]))
    assert all(e2 <= e1 * (1 + 1e-9) for e1, e2 in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-4 < errors[0]


def test_all_modes_kept_is_exact(beam, full_freqs):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY)
    assert cb.size == beam.dofs.size
    f_cb = hz(free_free_frequencies(cb.K, cb.M, 30))
    np.testing.assert_allclose(f_cb[6:30], full_freqs[6:30], rtol=1e-8)


# ---- data recovery ------------------------------------------------------------------------------
def test_interface_force_and_recovery_match_full_model_under_base_drive(beam):
    """Prescribed harmonic boundary motion u_b at omega: the full model gives u_i and the reaction F_b;
    the CB model gives q from (Omega^2 - w^2) q = w^2 M_qb u_b, then F_b = LTM x'' + LTM x, u_i = DTM x."""
    b = beam.dofs.indices(BOUNDARY)
    i = np.setdiff1d(np.arange(beam.dofs.size), b)
    Kd, Md = beam.stiffness.toarray(), beam.mass.toarray()
    ub = np.array([0.3, 1.0, 0.2, 0.05, -0.1, 0.02])
    w = 2 * np.pi * 40.0
    D = Kd - w ** 2 * Md
    ui = np.linalg.solve(D[np.ix_(i, i)], -D[np.ix_(i, b)] @ ub)
    Fb_full = D[np.ix_(b, b)] @ ub + D[np.ix_(b, i)] @ ui

    def cb_response(cb):
        nb = cb.n_boundary
        q = np.linalg.solve(cb.K[nb:, nb:] - w ** 2 * cb.M[nb:, nb:], w ** 2 * cb.M[nb:, :nb] @ ub)
        x = np.concatenate([ub, q])
        return cb.interface_force(x, -w ** 2 * x), cb.recover(x)

    exact = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY)
    Fb, ui_cb = cb_response(exact)
    np.testing.assert_allclose(Fb, Fb_full, rtol=1e-7, atol=1e-7 * np.abs(Fb_full).max())
    np.testing.assert_allclose(ui_cb, ui, rtol=1e-7, atol=1e-7 * np.abs(ui).max())
    truncated = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, cutoff_hz=500.0)
    Fb_t, ui_t = cb_response(truncated)
    assert np.max(np.abs(Fb_t - Fb_full)) < 2e-3 * np.abs(Fb_full).max()
    assert np.max(np.abs(ui_t - ui)) < 5e-3 * np.abs(ui).max()
    # acceleration recovery uses the same matrix
    np.testing.assert_array_equal(truncated.atm, truncated.dtm)


def test_interface_force_under_rigid_acceleration_is_newtons_law(beam):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=8)
    Xb = rigid_body_vectors(cb.boundary, [0, 0, 0]).toarray()
    X = rigid_body_vectors(beam.dofs, [0, 0, 0]).toarray()
    a = np.array([1.0, -2.0, 9.81, 0.1, 0.2, -0.3])
    xdd = np.concatenate([Xb @ a, np.zeros(cb.n_q)])       # steady rigid acceleration: q'' = 0
    x = np.concatenate([Xb @ (0.01 * a), np.zeros(cb.n_q)])  # any rigid displacement: no elastic force
    Fb = cb.interface_force(x, xdd)
    np.testing.assert_allclose(Xb.T @ Fb, X.T @ beam.mass.toarray() @ X @ a, rtol=1e-9)


# ---- residual vectors ---------------------------------------------------------------------------
def test_residual_vectors_make_the_static_response_exact(beam):
    """Fixed interface (u_b = 0), unit static loads at the tip: the truncated CB model misses the static
    flexibility of the cut-off modes; the residual vectors of the loaded DOF restore it exactly."""
    tip = [(25, 1), (25, 2), (13, 1)]
    n = beam.dofs.size
    b = beam.dofs.indices(BOUNDARY)
    i = np.setdiff1d(np.arange(n), b)
    rows = beam.dofs.indices(tip)
    F = np.zeros((n, len(tip)))
    F[rows, np.arange(len(tip))] = [1000.0, -500.0, 300.0]
    Kd = beam.stiffness.toarray()
    u_full = np.linalg.solve(Kd[np.ix_(i, i)], F[i])

    def static(cb):
        nb = cb.n_boundary
        out = beam.dofs.indices([(g, c) for g, c in zip(cb.output_dofs.grid, cb.output_dofs.component)])
        Phi = cb.dtm[:, nb:]
        assert np.array_equal(out, i)
        q = np.linalg.solve(cb.K[nb:, nb:], Phi.T @ F[i])
        return Phi @ q

    plain = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=2)
    aug = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=2, residual_dofs=tip)
    err_plain = np.abs(static(plain) - u_full).max() / np.abs(u_full).max()
    err_aug = np.abs(static(aug) - u_full).max() / np.abs(u_full).max()
    assert err_plain > 1e-3 and err_aug < 1e-10, (err_plain, err_aug)
    assert (aug.n_modes, aug.n_residual) == (2, 3)
    # still in CB form: residual vectors M-orthonormal to the modes and each other, K-diagonal
    r = check_cb(aug)
    assert r["cb_form"]["ok"], r["messages"]
    assert r["ok"], r["messages"]
    # frequency response at the tip below the cutoff improves too
    w = 2 * np.pi * 1.5
    Md = beam.mass.toarray()
    D = Kd - w ** 2 * Md
    u_w = np.linalg.solve(D[np.ix_(i, i)], F[i])

    def frf(cb):
        nb = cb.n_boundary
        Phi = cb.dtm[:, nb:]
        return Phi @ np.linalg.solve(cb.K[nb:, nb:] - w ** 2 * cb.M[nb:, nb:], Phi.T @ F[i])

    assert np.abs(frf(aug) - u_w).max() < 0.05 * np.abs(frf(plain) - u_w).max()


def test_dependent_residual_vectors_are_dropped(beam):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, residual_dofs=[(25, 1), (25, 2)])
    assert cb.n_residual == 0 and cb.dropped_residual_dofs == [(25, 1), (25, 2)]


def test_damping_is_carried_per_mode(beam):
    zeta = np.linspace(0.01, 0.02, 5)
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=5, damping=zeta,
                       residual_dofs=[(25, 2)], residual_damping=0.05)
    np.testing.assert_allclose(cb.damping, np.append(zeta, 0.05))
    B = cb.damping_matrix()
    nb = cb.n_boundary
    np.testing.assert_allclose(np.diag(B)[nb:], 2 * cb.damping * np.sqrt(cb.eigenvalues))
    assert np.all(B[:nb] == 0)


def test_bad_inputs_name_the_problem(beam):
    with pytest.raises(InputError, match="boundary DOF"):
        craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, residual_dofs=[(1, 2)])
    with pytest.raises(InputError, match="rigid-body motion"):
        craig_bampton(beam.stiffness, beam.mass, beam.dofs, [(1, 1), (1, 2), (1, 3)], n_modes=3,
                      backend="dense")
    with pytest.raises(InputError, match="grid 99"):
        craig_bampton(beam.stiffness, beam.mass, beam.dofs, [(99, 1)])


@pytest.mark.parametrize("n_el", [10, 24, 100, 200])
@pytest.mark.parametrize("free", [4, 5, 6])
@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "dense"] + ["dense"])
def test_a_boundary_that_leaves_one_rotation_free_is_refused_on_every_backend(n_el, free, backend):
    """Grid 1 (the stick's foot, at the origin) fixed in five of its six components: the stick turns freely
    about the sixth's axis through grid 1, K_ii is singular, and round-off decides the sign of its last
    pivot (these sticks' LDL' pivots and LAPACK's eigenvalues came out either way, about 1e-8 rad^2/s^2).
    The boundary's rigid motions decide it instead, whatever the factor."""
    b = stick(n_el=n_el)
    axis = "xyz"[free - 4]
    with pytest.raises(InputError, match=rf"does not restrain the rigid-body motion \+1 x rotation about {axis} "):
        craig_bampton(b.stiffness, b.mass, b.dofs, [(1, c) for c in range(1, 7) if c != free], n_modes=3,
                      backend=backend)


def test_unrestrained_motion_is_named_about_the_point_and_a_spring_to_ground_restrains_it(beam):
    foot = beam.dofs.indices([(1, c) for c in (1, 2, 3, 5, 6)])
    # the free motion, a rotation about x through grid 1 (the origin), about p = (0, 0, 5): the rotation
    # about x through p plus the translation e_x x p = (0, -5, 0), scaled so that its largest term is +1
    assert unrestrained_rigid_motion(beam.stiffness, beam.dofs, foot, (0.0, 0.0, 5.0)) == \
        "+1 x translation y -0.2 x rotation about x"
    assert unrestrained_rigid_motion(beam.stiffness, beam.dofs, beam.dofs.indices(BOUNDARY)) is None
    # a torsion spring to ground at the tip: rotation about x is no longer force-free, K_ii is regular, and
    # the same boundary gives the fixed-interface modes of the stick on its pinned foot and the spring (the
    # stressed rotation also joins q as a residual vector, as a liquid's tilt does)
    K = beam.stiffness.tolil()
    tip = beam.dofs.indices([(25, 4)])[0]
    K[tip, tip] += 1.0e6
    K = K.tocsr()
    assert unrestrained_rigid_motion(K, beam.dofs, foot) is None
    cb = craig_bampton(K, beam.mass, beam.dofs, [(1, c) for c in (1, 2, 3, 5, 6)], n_modes=4)
    i = np.setdiff1d(np.arange(beam.dofs.size), foot)
    lam = la.eigh(K.toarray()[np.ix_(i, i)], beam.mass.toarray()[np.ix_(i, i)], eigvals_only=True)[:4]
    assert cb.n_modes == 4
    np.testing.assert_allclose(cb.eigenvalues[:4], lam, rtol=1e-8)
    assert lam[0] > 1.0


# ---- assembly -----------------------------------------------------------------------------------
def test_assembly_without_reduction_equals_the_directly_built_model():
    whole = stick(n_el=24)
    lower = beam3d(nodes=np.column_stack([np.zeros(13), np.zeros(13), np.linspace(0, 5, 13)]), E=7e10, G=2.7e10,
                   A=0.01, Iy=2e-4, Iz=3e-4, J=4e-4, mass_per_length=30.0, first_grid=1)
    upper = stick(n_el=12, length=5.0, first_grid=13, z0=5.0)
    asm = assemble([("lower", lower.stiffness, lower.mass, lower.dofs),
                    ("upper", upper.stiffness, upper.mass, upper.dofs)])
    assert asm.dofs.size == whole.dofs.size and asm.modal_rows.size == 0
    f_ref = hz(free_free_frequencies(whole.stiffness.toarray(), whole.mass.toarray(), 20))
    f_asm = hz(free_free_frequencies(asm.K.toarray(), asm.M.toarray(), 20))
    np.testing.assert_allclose(f_asm[6:], f_ref[6:], rtol=1e-9)
    # same with both halves CB-reduced on the joint (grid 13), all modes kept: still exact
    cb_low = craig_bampton(lower.stiffness, lower.mass, lower.dofs, [(13, c) for c in range(1, 7)])
    cb_up = craig_bampton(upper.stiffness, upper.mass, upper.dofs, [(13, c) for c in range(1, 7)],
                          reference_point=(0, 0, 5.0))
    asm_cb = assemble([("lower", cb_low), ("upper", cb_up)])
    f_cb = hz(free_free_frequencies(asm_cb.K.toarray(), asm_cb.M.toarray(), 20))
    np.testing.assert_allclose(f_cb[6:], f_ref[6:], rtol=1e-8)
    assert asm_cb.dofs.size == 6 + cb_low.n_q + cb_up.n_q
    assert asm_cb.dofs.grid[asm_cb.modal_rows].min() >= MODAL_GRID_BASE
    # rigid-body vectors of the system are zero at modal rows; the system passes the checks
    X = asm_cb.rigid_body_vectors([0, 0, 0]).toarray()
    assert np.all(X[asm_cb.modal_rows] == 0)
    np.testing.assert_allclose(X.T @ asm_cb.M @ X,
                               rigid_body_vectors(whole.dofs, [0, 0, 0]).T @ whole.mass @
                               rigid_body_vectors(whole.dofs, [0, 0, 0]).toarray(), rtol=1e-9, atol=1e-8)
    # recovery into a substructure: its coordinates and its physical response
    w, V = la.eigh(asm_cb.K.toarray(), asm_cb.M.toarray())
    mode = V[:, 8]
    x_up = asm_cb.substructure_response("upper", mode)
    assert x_up.shape == (cb_up.size,)
    u_up = cb_up.recover(x_up)
    assert u_up.shape == (cb_up.output_dofs.size,)
    # joint force balance: the forces of the two halves at the joint cancel for a free-free mode
    xdd = -w[8] * mode
    f_low = asm_cb.interface_force("lower", mode, xdd)
    f_up = asm_cb.interface_force("upper", mode, xdd)
    np.testing.assert_allclose(f_low + f_up, 0, atol=1e-6 * np.abs(f_low).max())


def test_assembly_coordinate_mismatch_names_the_grid():
    a = stick(n_el=4, length=2.0)
    b = stick(n_el=4, length=2.0, first_grid=5, z0=2.001)
    with pytest.raises(InputError, match=r"grid 5 is at \[0.0, 0.0, 2.0\] in substructure 'a' but at "
                                         r"\[0.0, 0.0, 2.001\] in substructure 'b'"):
        assemble([("a", a.stiffness, a.mass, a.dofs), ("b", b.stiffness, b.mass, b.dofs)])


# ---- model checks -------------------------------------------------------------------------------
def test_checks_pass_on_a_clean_cb_model_and_report_mass_properties(beam):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=10)
    r = check_cb(cb)
    assert r["ok"], r["messages"]
    total = 30.0 * 10.0 + 50.0
    np.testing.assert_allclose(r["rigid_body_mass"]["mass"], [total] * 3, rtol=1e-9)
    zcg = (300.0 * 5.0 + 50.0 * 10.0) / total
    np.testing.assert_allclose(r["rigid_body_mass"]["cg"], [0.0, 0.0, zcg], atol=1e-9)
    assert r["free_free"]["n_rigid_expected"] == 6
    assert r["free_free"]["max_rigid_frequency_hz"] < 1e-4
    assert r["grounding"]["ok"]
    frac = np.array(r["modal_effective_mass"]["cumulative_fraction"])
    assert np.all(np.diff(frac, axis=0) >= -1e-15) and np.all(frac <= 1 + 1e-12)
    assert r["modal_effective_mass"]["total_fraction"]["x"] > 0.8    # lateral bending carries the mass
    # a full model passes the same checks (no CB sections)
    rf = check_model(beam.stiffness, beam.mass, beam.dofs)
    assert rf["ok"], rf["messages"]
    assert "cb_form" not in rf and "modal_effective_mass" not in rf


def test_checks_flag_a_grounded_model(beam):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=10)
    K = cb.K.copy()
    K[1, 1] += 1e3          # a 1 kN/m spring from grid 1, y, to ground
    r = check_model(K, cb.M, cb.boundary, n_modal=cb.n_q)
    assert not r["ok"]
    assert not r["grounding"]["ok"] and "y" in r["grounding"]["flagged"]
    assert r["grounding"]["per_direction"]["y"]["max_residual_force"] == pytest.approx(1e3, rel=1e-6)
    assert r["grounding"]["per_direction"]["y"]["at"] == "grid 1 component 2"
    assert not r["free_free"]["ok"] and r["free_free"]["max_rigid_frequency_hz"] > 1e-4
    assert any("grounding" in m for m in r["messages"])
    assert any("rigid-body modes are not below" in m for m in r["messages"])


def test_checks_flag_a_nonsymmetric_model_and_a_broken_cb_form(beam):
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=10)
    K = cb.K.copy()
    K[7, 2] += 1e-3 * np.abs(K).max()
    r = check_model(K, cb.M, cb.boundary, n_modal=cb.n_q)
    assert not r["ok"] and not r["symmetry"]["ok"]
    assert r["symmetry"]["stiffness_asymmetry"] == pytest.approx(1e-3, rel=1e-6)
    assert any("stiffness is not symmetric" in m for m in r["messages"])
    M = cb.M.copy()
    M[8, 8] *= 1.01
    r2 = check_model(cb.K, M, cb.boundary, n_modal=cb.n_q)
    assert not r2["cb_form"]["ok"] and any("modal mass is not I" in m for m in r2["messages"])


def test_sparse_lanczos_path_matches_dense(beam, monkeypatch):
    import freefree.cb as cbmod
    dense = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, cutoff_hz=300.0)
    monkeypatch.setattr(cbmod, "DENSE_INTERIOR_MAX", 0)
    sparse = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, cutoff_hz=300.0)
    assert sparse.n_modes == dense.n_modes
    np.testing.assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-9)
    np.testing.assert_allclose(sparse.K[:6, :6], dense.K[:6, :6], rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "dense"])
def test_modes_below_a_cutoff_are_counted_first_and_found_in_one_lanczos_run(backend, monkeypatch):
    """A cutoff alone: the Sturm count of K_ii - lambda_cut M_ii says how many modes lie below, one Lanczos
    run computes that many, and they are LAPACK's (the dense path); without a count (a backend with no
    inertia) the guess-and-double loop finds the same modes with more runs. Tolerance 1e-6: this 400-element
    beam's lowest eigenvalues are known in double precision to about eps lambda_max / lambda_1, 7e-7 (two
    Lanczos runs of different sizes differ by 3e-7)."""
    import freefree.cb as cbmod
    long = stick(n_el=400)
    cut = 2000.0
    monkeypatch.setattr(cbmod, "DENSE_INTERIOR_MAX", 10**5)
    dense = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, backend=backend)
    monkeypatch.setattr(cbmod, "DENSE_INTERIOR_MAX", 0)
    runs, count = [], []
    lanczos, below = cbmod._sparse_fixed_interface_modes, cbmod.modes_below
    monkeypatch.setattr(cbmod, "_sparse_fixed_interface_modes", lambda *a: runs.append(a[-1]) or lanczos(*a))
    monkeypatch.setattr(cbmod, "modes_below", lambda *a: count.append(below(*a)) or count[-1])
    counted = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, backend=backend)
    assert dense.n_modes > 40 and count == [dense.n_modes]
    assert runs == [dense.n_modes + max(2, dense.n_modes // 20)]      # a few above, none missing
    np.testing.assert_allclose(counted.eigenvalues, dense.eigenvalues, rtol=1e-6)
    runs.clear()
    monkeypatch.setattr(cbmod, "modes_below", lambda *a: None)
    doubled = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, backend=backend)
    assert len(runs) >= 3 and runs[0] == 20 and doubled.n_modes == dense.n_modes
    np.testing.assert_allclose(doubled.eigenvalues, dense.eigenvalues, rtol=1e-6)
    # a count off by three (an inertia a backend got wrong) is seen and the loop goes on
    runs.clear()
    monkeypatch.setattr(cbmod, "modes_below", lambda *a: below(*a) - 3)
    short = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, backend=backend)
    assert len(runs) == 2 and short.n_modes == dense.n_modes
    # a run that finds fewer below the cutoff than counted (a repeated eigenvalue Lanczos missed) goes on
    runs.clear()
    monkeypatch.setattr(cbmod, "modes_below", below)

    def first_run_misses_the_lowest(*args):
        runs.append(args[-1])
        lam, V = lanczos(*args)
        if len(runs) == 1:
            keep = np.argsort(lam)[1:]
            return lam[keep], V[:, keep]
        return lam, V
    monkeypatch.setattr(cbmod, "_sparse_fixed_interface_modes", first_run_misses_the_lowest)
    missed = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, backend=backend)
    assert len(runs) == 2 and missed.n_modes == dense.n_modes
    monkeypatch.setattr(cbmod, "_sparse_fixed_interface_modes", lambda *a: runs.append(a[-1]) or lanczos(*a))
    # a count given with the cutoff: at most that many, the lowest, in one run
    runs.clear()
    monkeypatch.setattr(cbmod, "modes_below", below)
    capped = craig_bampton(long.stiffness, long.mass, long.dofs, BOUNDARY, cutoff_hz=cut, n_modes=10,
                           backend=backend)
    assert runs == [10]
    np.testing.assert_allclose(capped.eigenvalues, dense.eigenvalues[:10], rtol=1e-6)


def test_modal_coordinates_move_with_the_rigid_motions_only_where_the_constraint_modes_miss_them(beam):
    """A structure (K X = 0): the constraint modes carry the rigid motions, X_q is None. A liquid on a rigid
    tank grid, its free surface interior: the constraint modes keep the surface level under a rotation, and
    X_q (all modes kept) makes T [X_b; X_q] the exact rigid motion, the surface turning with the tank."""
    from freefree.fluids import rigid_tank_liquid
    cb = craig_bampton(beam.stiffness, beam.mass, beam.dofs, BOUNDARY, n_modes=8)
    assert cb.rigid_q is None
    liquid = rigid_tank_liquid("box", (0.4, 0.3, 0.5), 0.3, 1000.0, 9.81, n=4)
    w = [(liquid.grid, c) for c in range(1, 7)]
    n_f = liquid.dofs.size                       # the free-surface DOF; [w; f] has 6 more
    X = rigid_body_vectors(liquid_dofs := _liquid_dofs(liquid), (0, 0, 0)).toarray()
    full = craig_bampton(liquid.stiffness, liquid.mass, liquid_dofs, w)               # every mode
    assert full.n_q == n_f and full.rigid_q is not None
    T_i = full.dtm                                                                    # interior rows of T
    np.testing.assert_allclose(T_i @ np.vstack([X[:6], full.rigid_q]), X[6:], atol=1e-10)
    # truncated to two modes: the missed tilts join q as residual vectors, and X_q is exact again
    two = craig_bampton(liquid.stiffness, liquid.mass, liquid_dofs, w, n_modes=2)
    assert two.n_modes == 2 and two.n_rigid_residual == 2 and full.n_rigid_residual == 0
    np.testing.assert_allclose(two.dtm @ np.vstack([X[:6], two.rigid_q]), X[6:], atol=1e-10)
    relaxed = T_i[:, :6] @ X[:6]                       # without X_q: the surface stays level (rotations)
    assert np.abs(relaxed[:, 3:5] - X[6:, 3:5]).max() > 0.05
    np.testing.assert_allclose(relaxed[:, :3], X[6:, :3], atol=1e-10)     # translations carry no tilt


def _liquid_dofs(liquid):
    from freefree.dofsets import DofTable
    grid_rows = DofTable([liquid.grid] * 6, list(range(1, 7)), [liquid.grid_position] * 6)
    return DofTable(np.concatenate([grid_rows.grid, liquid.dofs.grid]),
                    np.concatenate([grid_rows.component, liquid.dofs.component]),
                    np.vstack([grid_rows.xyz, liquid.dofs.xyz]))


def test_no_augmentation_for_a_structure_however_ill_conditioned():
    """K X = 0 decides, not the round-off of Psi X_b (which grows with the conditioning of K_ii: a
    400-element steel beam in metres)."""
    nodes = np.column_stack([np.zeros(401), np.zeros(401), np.linspace(0.0, 40.0, 401)])
    b = beam3d(nodes=nodes, E=2.1e11, G=8.1e10, A=0.01, Iy=2e-4, Iz=3e-4, J=4e-4, mass_per_length=78.5)
    cb = craig_bampton(b.stiffness, b.mass, b.dofs, BOUNDARY, n_modes=6)
    assert cb.rigid_q is None and cb.n_rigid_residual == 0 and cb.n_q == 6


def test_augmentation_and_residual_dofs_give_one_diagonal_residual_block():
    """The liquid's missed tilts and load residual vectors are diagonalised together: K_qq stays diagonal
    (the CB form, and the frequencies its modal damping uses)."""
    from freefree.fluids import rigid_tank_liquid
    liquid = rigid_tank_liquid("box", (0.4, 0.3, 0.5), 0.3, 1000.0, 9.81, n=4)
    dofs = _liquid_dofs(liquid)
    w = [(liquid.grid, c) for c in range(1, 7)]
    surface = [(int(g), int(c)) for g, c in zip(liquid.dofs.grid[:3], liquid.dofs.component[:3])]
    cb = craig_bampton(liquid.stiffness, liquid.mass, dofs, w, n_modes=2, residual_dofs=surface)
    assert cb.n_rigid_residual == 2 and cb.n_residual >= 4
    Kqq = cb.K[6:, 6:]
    assert np.abs(Kqq - np.diag(np.diag(Kqq))).max() < 1e-9 * np.abs(np.diag(Kqq)).max()
    np.testing.assert_allclose(np.diag(Kqq), cb.eigenvalues, rtol=1e-12)
    X = rigid_body_vectors(dofs, (0, 0, 0)).toarray()
    np.testing.assert_allclose(cb.dtm @ np.vstack([X[:6], cb.rigid_q]), X[6:], atol=1e-10)


def test_the_check_report_of_a_liquid_cb_model_has_the_whole_liquid_mass_properties():
    """check_cb moves the modal coordinates with the rigid motions too: the reported rigid-body mass of a
    reduced liquid is its rho V, c.g. and rigid inertia about the reference point, not a level surface's."""
    from freefree.fluids import rigid_tank_liquid
    liquid = rigid_tank_liquid("box", (0.4, 0.3, 0.5), 0.3, 1000.0, 9.81, n=4)
    dofs = _liquid_dofs(liquid)
    w = [(liquid.grid, c) for c in range(1, 7)]
    X = rigid_body_vectors(dofs, (0, 0, 0)).toarray()
    whole = X.T @ np.asarray(liquid.mass) @ X              # the unreduced liquid's X'MX
    cb = craig_bampton(liquid.stiffness, liquid.mass, dofs, w, n_modes=3)
    np.testing.assert_allclose(check_cb(cb, point=(0, 0, 0))["rigid_body_mass"]["matrix"], whole,
                               rtol=1e-9, atol=1e-9 * np.abs(whole).max())
    np.testing.assert_allclose(check_cb(cb, point=(0, 0, 0))["rigid_body_mass"]["mass"], 1000.0 * 0.4 * 0.3 * 0.3,
                               rtol=1e-12)       # per translation direction
