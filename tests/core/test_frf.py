"""Frequency response (freefree.frf) against independent references: closed-form 2-DOF receptance, direct
solve with the equivalent damping matrix, pyyeti, the rigid-body mass line; residual vectors; bad input."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import scipy.sparse as sp

from freefree import frf
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.builders.beam2d import planar_beam
from freefree.dofsets import DofTable
from freefree.eigen import lowest_modes
from freefree.erd import erd_transform
from freefree.errors import InputError
from freefree.frf.coupled import EIGEN_COST_SOLVES

ENDS = [(1, 2), (11, 2)]
TWO_PI = 2 * np.pi


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def beam_case(compression=2000.0, control=True, prestress=("dead",)):
    """The paper's beam (docs/method.md 8) as an ERD system: (ErdModel, beam, controlled K, EigenSolution)."""
    b = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=compression)
    em = prepare(Model(b.dofs, b.mass, b.stiffness, {"dead": b.geometric_stiffness["dead"]}),
                 ErdSettings((0, 0, 0), (2, 6), ENDS))
    pre = list(prestress) if compression else []
    r = analyse_case(em, CaseSpec("c", pre, control), EigenSettings(n_modes=22, method="dense"))
    K = em.stiffness(pre)[0]
    if control:
        K = K.with_rr(np.array(r["control"]["krr_after"]))
    return em, b, K, r.solution


def hz_of(sol):
    return np.sqrt(np.abs(sol.eigenvalues)) / TWO_PI


# ---- closed form 2-DOF ------------------------------------------------------------------------------
def test_two_dof_free_free_chain_closed_form_modal_and_direct():
    m1, m2, k, c = 2.0, 3.0, 1.0e4, 5.0
    dofs = DofTable([1, 2], [1, 1], [[0, 0, 0], [1, 0, 0]])
    M = sp.csr_matrix(np.diag([m1, m2]))
    Kabs = sp.csr_matrix(k * np.array([[1.0, -1.0], [-1.0, 1.0]]))
    Cabs = (c / k) * Kabs                               # damper in parallel with the spring
    em = prepare(Model(dofs, M, Kabs), ErdSettings((0, 0, 0), (1,), [(1, 1)]))
    sol = lowest_modes(em.K, em.M, 2, method="dense")
    C = erd_transform(Cabs, em.X, em.m_rows)
    zeta = (c / k) * np.sqrt(np.abs(sol.eigenvalues)) / 2.0       # stiffness-proportional: zeta = c w / 2k
    f = frf.frequency_grid(0.5, 40.0, 80, clustered_about=hz_of(sol))
    w = TWO_PI * f
    z = k + 1j * w * c
    det = (z - w**2 * m1) * (z - w**2 * m2) - z**2
    H = np.array([[z - w**2 * m2, z], [z, z - w**2 * m1]]) / det      # receptance (2 x 2 x nf)
    outs = [frf.dof_output("x1", dofs, [1, 1], "displacement"), frf.dof_output("a2", dofs, [2, 1])]
    rec = frf.recovery(outs, em.X, em.m_rows)
    for rows, amps in (([0], [1.0]), ([1], [2.0 * np.exp(0.3j)]), ([0, 1], [1.0, -0.5j])):
        F_abs = np.zeros(2, complex)
        F_abs[rows] = amps
        x = np.einsum("ijf,j->if", H, F_abs)
        expected = [x[0], -w**2 * x[1]]
        F = frf.erd_load(em.X, em.m_rows, 2, rows, amps)              # force at the c-set DOF 1 too
        ym = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, em.K, F, f, zeta).recover(rec)
        yd, _ = frf.direct_response(em.K, em.M, F, f, rec, C=C)
        for got_m, got_d, e in zip(ym, yd, expected):
            assert rel(got_m[0], e) < 1e-10
            assert rel(got_d[0], e) < 1e-10


def backends():
    from freefree.factor import available_backends
    return [b for b in available_backends() if b != "dense"]


@pytest.mark.parametrize("backend", backends())
def test_direct_at_a_fixed_base_resonance_undamped(backend):
    """At w^2 = k / m2 the m-block A_mm = k - w^2 m2 is exactly singular (the chain fixed at the c-set
    resonates) while the bordered system is not: the solve falls back to the whole bordered matrix."""
    m1, m2 = 2.0, 3.0
    k = TWO_PI**2 * m2                                   # f = 1 Hz exactly
    dofs = DofTable([1, 2], [1, 1], [[0, 0, 0], [1, 0, 0]])
    em = prepare(Model(dofs, sp.csr_matrix(np.diag([m1, m2])),
                       sp.csr_matrix(k * np.array([[1.0, -1.0], [-1.0, 1.0]]))),
                 ErdSettings((0, 0, 0), (1,), [(1, 1)]))
    f = np.array([0.5, 1.0, 2.0])
    w = TWO_PI * f
    det = (k - w**2 * m1) * (k - w**2 * m2) - k**2
    x2 = k / det                                          # unit force at DOF 1
    rec = frf.recovery([frf.dof_output("x2", dofs, [2, 1], "displacement")], em.X, em.m_rows)
    F = frf.erd_load(em.X, em.m_rows, 2, [0], [1.0])
    y, info = frf.direct_response(em.K, em.M, F, f, rec, backend=backend)
    assert rel(y[0][0], x2) < 1e-12 and info["backend"] == backend


@pytest.mark.parametrize("backend", backends())
def test_direct_sparse_backends_equal_dense(backend):
    em, b, K, sol = beam_case()
    f = frf.frequency_grid(1.0, 400.0, 30)
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [11, 2], "amplitude": 1.0, "phase_deg": 10}])
    C = erd_transform(1e-4 * b.stiffness, em.X, em.m_rows)
    dense = [frf.split_bordered(A.to_dense(), 2) for A in (K, em.M, C)]
    qd = frf.direct_frf(*dense[:2], F, f, C=dense[2], structural_g=0.01)
    qs = frf.direct_frf(K, em.M, F, f, C=C, structural_g=0.01, backend=backend)
    assert rel(qs, qd) < 1e-10
    # nonsymmetric stiffness (follower load with K^cor of the open beam): numpy per-frequency reference
    Kn = em.stiffness(["dead"])[0] + erd_transform(b.follower_correction, em.X, em.m_rows)
    assert Kn.asymmetry() > 1e-6
    Kd, Md, Cd = Kn.to_dense(), em.M.to_dense(), C.to_dense()
    ref = np.column_stack([np.linalg.solve(Kd * (1 + 0.01j) - (TWO_PI * fj) ** 2 * Md + 1j * TWO_PI * fj * Cd, F)
                           for fj in f])
    assert rel(frf.direct_frf(Kn, em.M, F, f, C=C, structural_g=0.01, backend=backend), ref) < 1e-10


# ---- modal (all modes) == direct with the equivalent damping ----------------------------------------
@pytest.mark.parametrize("control", [True, False])
def test_modal_all_modes_equals_direct_with_equivalent_damping(control):
    em, b, K, sol = beam_case(control=control)
    if not control:
        assert sol.eigenvalues[0] < -1000.0                          # the pendulum mode is there
    fn = hz_of(sol)
    zeta = frf.modal_damping(fn, table=[[0.0, 0.01], [100.0, 0.02], [400.0, 0.05]])
    C = frf.modal_damping_matrix(em.M, sol.eigenvalues, sol.vectors, zeta)
    f = frf.frequency_grid(1.0, 400.0, 150, clustered_about=fn)
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [11, 2], "amplitude": 1.0},
                                                       {"dof": [6, 6], "amplitude": 0.4, "phase_deg": 30.0}])
    outs = [frf.dof_output("tip", b.dofs, [11, 2]), frf.dof_output("mid", b.dofs, [6, 2], "velocity"),
            frf.otm_output("all", np.eye(22)[::3], 22, "displacement")]
    rec = frf.recovery(outs, em.X, em.m_rows)
    ym = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, zeta).recover(rec)
    info = {}
    yd = rec.combine(frf.direct_frf(K, em.M, F, f, C=C, recovery_matrix=rec.S, info=info), f)
    assert info["max_relative_residual"] < 1e-10
    for a, d in zip(ym, yd):
        assert rel(a, d) < 1e-8
    # structural damping g: K (1 + i g) projects to lambda (1 + i g)
    ym = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, np.zeros(22),
                            structural_g=0.03).recover(rec)
    yd, _ = frf.direct_response(K, em.M, F, f, rec, structural_g=0.03)
    for a, d in zip(ym, yd):
        assert rel(a, d) < 1e-8


@pytest.mark.parametrize("g", [0.0, 0.03])
@pytest.mark.parametrize("method, n_freq", [("auto", 60), ("auto", 200), ("state-space eigen", 60),
                                            ("per-frequency", 200)])
def test_coupled_viscous_damper_modal_equals_direct(method, n_freq, g):
    """All modes kept, a dashpot coupling them (the rigid rotation too): modal = direct, on either solver of
    the coupled modal equations (auto: per frequency on a short grid, reduced once on a long one)."""
    em, b, K, sol = beam_case()
    rows = b.dofs.indices([(3, 2), (8, 2)])
    Cabs = np.zeros((22, 22))
    Cabs[np.ix_(rows, rows)] = 4.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])    # a dashpot between two points
    C = erd_transform(sp.csr_matrix(Cabs), em.X, em.m_rows)
    f = frf.frequency_grid(2.0, 300.0, n_freq)
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [6, 2], "amplitude": 1.0}])
    rec = frf.recovery([frf.dof_output("tip", b.dofs, [11, 2])], em.X, em.m_rows)
    resp = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, np.full(22, 0.01), C=C,
                              structural_g=g, coupled_method=method)
    assert resp.info["viscous_coupled"]
    auto_eigen = method == "auto" and n_freq >= EIGEN_COST_SOLVES[bool(g)]
    expected = "state-space eigen" if method == "state-space eigen" or auto_eigen else "per-frequency"
    assert resp.info["coupled_solver"] == expected
    assert resp.info["coupled_modes"] == 22 and resp.info["coupled_rigid_modes"] == 2
    zeta_C = frf.modal_damping_matrix(em.M, sol.eigenvalues, sol.vectors, np.full(22, 0.01))
    yd, _ = frf.direct_response(K, em.M, F, f, rec, C=C + zeta_C, structural_g=g)
    assert rel(resp.recover(rec)[0], yd[0]) < 1e-8


# ---- residual vectors -------------------------------------------------------------------------------
def test_residual_vectors_reduce_truncation_error():
    em, b, K, sol = beam_case()
    zeta = np.full(22, 0.02)
    C = frf.modal_damping_matrix(em.M, sol.eigenvalues, sol.vectors, zeta)
    f = frf.frequency_grid(1.0, 150.0, 120)
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [11, 2], "amplitude": 1.0},
                                                       {"dof": [4, 6], "amplitude": 0.2}])
    rec = frf.recovery([frf.dof_output("mid", b.dofs, [6, 2]), frf.dof_output("tip", b.dofs, [11, 2]),
                        frf.dof_output("rot", b.dofs, [4, 6], "displacement")], em.X, em.m_rows)
    ref, _ = frf.direct_response(K, em.M, F, f, rec, C=C)
    errors = {}
    for n in (4, 6, 8):              # symmetric and antisymmetric modes alternate: add them in pairs
        for rv in (False, True):
            r = frf.modal_response(sol.eigenvalues[:n], sol.vectors[:, :n], em.M, K, F, f, zeta[:n],
                                   residual_vectors=rv)
            errors[n, rv] = max(rel(a, d) for a, d in zip(r.recover(rec), ref))
            if rv:
                B = r.basis.vectors
                assert r.basis.n_residual == 1 and r.info["residual_vectors_used"] == 1
                np.testing.assert_allclose(B.T @ em.M.matvec(B), np.eye(n + 1), atol=1e-10)
                kb = B.T @ K.matvec(B)
                assert np.abs(kb - np.diag(np.diag(kb))).max() < 1e-8 * np.abs(kb).max()
    for rv in (False, True):
        assert errors[4, rv] > errors[6, rv] > errors[8, rv]
    for n in (4, 6, 8):
        assert errors[n, True] < 0.5 * errors[n, False]
    assert errors[8, True] < 1e-3 < errors[8, False]
    full = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, zeta, residual_vectors=True)
    assert full.basis.n_residual == 0              # all modes kept: nothing left for a residual vector


def test_residual_vectors_on_the_sparse_path_match_dense():
    em, b, K, sol = beam_case()
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [6, 2], "amplitude": 1.0, "phase_deg": 45}])
    dense = frf.split_bordered(K.to_dense(), 2), frf.split_bordered(em.M.to_dense(), 2)
    psi_s = frf.residual_vectors(K, em.M, sol.eigenvalues[:4], sol.vectors[:, :4], F.real, backend="superlu")
    psi_d = frf.residual_vectors(*dense, sol.eigenvalues[:4], sol.vectors[:, :4], F.real)
    sign = np.sign(psi_s[np.argmax(np.abs(psi_s[:, 0])), 0] / psi_d[np.argmax(np.abs(psi_s[:, 0])), 0])
    np.testing.assert_allclose(psi_s, sign * psi_d, atol=1e-9 * np.abs(psi_d).max())


# ---- pyyeti -----------------------------------------------------------------------------------------
def test_free_free_beam_matches_pyyeti_freqdirect():
    ode = pytest.importorskip("pyyeti.ode")
    em, b, K, sol = beam_case(compression=0.0)
    beta = 2.0e-4                                              # C = beta K: zeta_i = beta w_i / 2
    Cabs = beta * b.stiffness
    f = frf.frequency_grid(1.0, 700.0, 120, clustered_about=hz_of(sol))
    Fabs = np.zeros(22, complex)
    Fabs[b.dofs.index(11, 2)] = 1.0
    Fabs[b.dofs.index(5, 6)] = 0.3 * np.exp(1j * np.deg2rad(60.0))
    ref = ode.FreqDirect(b.mass.toarray(), Cabs.toarray(), b.stiffness.toarray()).fsolve(
        np.outer(Fabs, np.ones(f.size)), f)
    rows = [b.dofs.index(11, 2), b.dofs.index(5, 6)]
    F = frf.erd_load(em.X, em.m_rows, 22, rows, Fabs[rows])
    rec = frf.recovery([frf.otm_output("a", np.eye(22), 22, "acceleration"),
                        frf.otm_output("v", np.eye(22), 22, "velocity"),
                        frf.otm_output("d", np.eye(22), 22, "displacement")], em.X, em.m_rows)
    zeta = beta * np.sqrt(np.abs(sol.eigenvalues)) / 2.0
    ym = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, zeta).recover(rec)
    yd, _ = frf.direct_response(K, em.M, F, f, rec, C=erd_transform(Cabs, em.X, em.m_rows))
    for y in (ym, yd):
        assert rel(y[0], ref.a) < 1e-8
        assert rel(y[1], ref.v) < 1e-8
        assert rel(y[2], ref.d) < 1e-8


# ---- rigid-body mass line ---------------------------------------------------------------------------
def test_low_frequency_acceleration_tends_to_rigid_body_mass_line():
    em, b, K, sol = beam_case(compression=0.0)
    rows = [b.dofs.index(11, 2), b.dofs.index(4, 6), b.dofs.index(7, 2)]
    amps = [1.0, 0.25, -0.6]
    Fabs = np.zeros(22)
    Fabs[rows] = amps
    X = em.X.toarray()
    a_rigid = X @ np.linalg.solve(X.T @ b.mass.toarray() @ X, X.T @ Fabs)       # a = X (X'MX)^-1 X'F
    F = frf.erd_load(em.X, em.m_rows, 22, rows, amps)
    f = np.array([0.01])
    rec = frf.recovery([frf.otm_output("a", np.eye(22), 22)], em.X, em.m_rows)
    for n in (2, 4, 22):
        y = frf.modal_response(sol.eigenvalues[:n], sol.vectors[:, :n], em.M, K, F, f,
                               np.full(n, 0.02)).recover(rec)[0][:, 0]
        assert rel(y, a_rigid) < 1e-6
    y, _ = frf.direct_response(K, em.M, F, f, rec, structural_g=0.02)
    assert rel(y[0][:, 0], a_rigid) < 1e-6
    assert rel(y[0][:, 0], a_rigid) > 0                       # not trivially the same numbers


# ---- chunks, grids ----------------------------------------------------------------------------------
def test_frequency_chunks_join_to_the_single_run():
    em, b, K, sol = beam_case()
    f = frf.frequency_grid(1.0, 300.0, 41)
    F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [11, 2], "amplitude": 1.0}])
    S = frf.recovery([frf.dof_output("tip", b.dofs, [11, 2])], em.X, em.m_rows).S
    whole = frf.direct_frf(K, em.M, F, f, structural_g=0.02, recovery_matrix=S)
    chunks = frf.frequency_chunks(f, 4)
    assert len(chunks) == 4 and np.array_equal(np.concatenate(chunks), f)
    parts = [frf.direct_frf(K, em.M, F, c, structural_g=0.02, recovery_matrix=S) for c in chunks]
    assert np.array_equal(np.concatenate(parts, axis=-1), whole)
    assert len(frf.frequency_chunks(f[:3], 10)) == 3


def test_clustered_grid_resolves_a_one_percent_peak():
    fn = np.array([12.0, 31.88, 95.7, 190.0, 500.0])
    f = frf.frequency_grid(10.0, 200.0, 50, clustered_about=fn, damping=0.01)
    assert np.all(np.diff(f) > 0) and f[0] == 10.0 and f[-1] == 200.0
    for fi in fn[:4]:
        assert np.count_nonzero(np.abs(f - fi) <= 0.01 * fi * (1 + 1e-9)) >= 5
        w, wn = TWO_PI * f, TWO_PI * fi
        h = 1.0 / np.abs(wn**2 - w**2 + 2j * 0.01 * wn * w)
        near = np.abs(f - fi) < 0.2 * fi
        assert h[near].max() > 0.99 / (2 * 0.01 * wn**2)
    assert not np.any(f > 200.0)
    only = frf.frequency_grid(10.0, 200.0, clustered_about=fn)           # FREQ3-like, no base count
    assert only[0] == 10.0 and only[-1] == 200.0 and only.size > 4 * 19
    log = frf.frequency_grid(1.0, 1000.0, 4, spacing="log")
    np.testing.assert_allclose(log, [1, 10, 100, 1000])
    assert frf.frequency_grid(values=[5, 1, 5, 3]).tolist() == [1, 3, 5]


def test_damping_forms():
    f = np.array([0.0, 50.0, 100.0, 300.0])
    assert frf.modal_damping(f, modal=0.02).tolist() == [0.02] * 4
    np.testing.assert_allclose(frf.modal_damping(f, table=[[50, 0.01], [150, 0.03]]),
                               [0.01, 0.01, 0.02, 0.03])
    assert frf.modal_damping(f, per_mode=[0.1, 0.2, 0.3, 0.4, 0.5]).tolist() == [0.1, 0.2, 0.3, 0.4]
    assert frf.modal_damping(f).tolist() == [0.0] * 4


# ---- results: curves, comparison, csv, svg ----------------------------------------------------------
def test_comparison_of_dead_load_and_unloaded_beam_and_plot():
    out = []
    f = None
    for name, compression in (("unloaded", 0.0), ("dead", 2000.0)):
        em, b, K, sol = beam_case(compression=compression)
        f = frf.frequency_grid(20.0, 50.0, 61, clustered_about=[31.88, 35.61])
        F = frf.excitation_load(b.dofs, em.X, em.m_rows, [{"dof": [11, 2], "amplitude": 1.0}])
        outs = [frf.dof_output("tip_acc", b.dofs, [11, 2], unit="m/s^2")]
        y = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, f, np.full(22, 0.01)).recover(
            frf.recovery(outs, em.X, em.m_rows))
        out.append((name, frf.output_curves(outs, y, f)))
    c = out[0][1][0]
    assert set(c) >= {"name", "quantity", "real", "imag", "magnitude", "phase_deg", "peak"}
    assert c["peak"]["frequency_hz"] == pytest.approx(35.61, rel=2e-3)
    comp = frf.comparison(out)
    row = comp["outputs"][0]
    assert comp["reference_case"] == "unloaded" and row["name"] == "tip_acc"
    assert row["cases"][0]["frequency_change_percent"] == 0.0
    assert row["cases"][1]["peak"]["frequency_hz"] == pytest.approx(31.88, rel=2e-3)
    assert row["cases"][1]["frequency_change_percent"] == pytest.approx(100 * (31.88 / 35.61 - 1), abs=0.3)
    csv = frf.curves_csv(f, out[1][1])
    lines = csv.strip().split("\n")
    assert len(lines) == f.size + 1 and lines[0].startswith("frequency_hz,tip_acc.real")
    svg = frf.plot_svg("tip_acc", [(n, f, np.array(cs[0]["magnitude"])) for n, cs in out],
                       unit="m/s^2", quantity="acceleration")
    root = ET.fromstring(svg)
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "unloaded" in texts and "dead" in texts and "frequency [Hz]" in texts
    assert len(list(root.iter("{http://www.w3.org/2000/svg}polyline"))) == 2


# ---- bad input --------------------------------------------------------------------------------------
def test_bad_input_gives_clear_input_errors():
    b = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0)
    with pytest.raises(InputError, match=r"frf.outputs\[tip\].dof.*grid 99 is not in the DOF table"):
        frf.dof_output("tip", b.dofs, [99, 2])
    with pytest.raises(InputError, match=r"frf.outputs\[tip\].quantity"):
        frf.dof_output("tip", b.dofs, [11, 2], "jerk")
    with pytest.raises(InputError, match=r"frf.outputs\[iface\].otm.*22 columns.*\(2, 21\)"):
        frf.otm_output("iface", np.ones((2, 21)), 22)
    with pytest.raises(InputError, match=r"frf.excitation\[1\].dof"):
        frf.excitation_load(b.dofs, sp.csr_matrix((22, 2)), np.arange(20),
                            [{"dof": [1, 2]}, {"dof": [11, 3]}])
    with pytest.raises(InputError, match=r"frf.damping.modal.*>= 0"):
        frf.modal_damping([1.0, 2.0], modal=-0.01)
    with pytest.raises(InputError, match=r"frf.damping.table row 2"):
        frf.modal_damping([1.0], table=[[0, 0.01], [10, -0.02]])
    with pytest.raises(InputError, match=r"frf.damping.per_mode\[1\]"):
        frf.modal_damping([1.0, 2.0], per_mode=[0.01, -0.02])
    with pytest.raises(InputError, match=r"frf.damping.per_mode.*1 values for 2 modes"):
        frf.modal_damping([1.0, 2.0], per_mode=[0.01])
    with pytest.raises(InputError, match=r"frf.damping.structural"):
        frf.structural_damping(-0.1)
    with pytest.raises(InputError, match=r"frf.frequencies.*empty"):
        frf.frequency_grid()
    with pytest.raises(InputError, match=r"frf.frequencies.values.*empty"):
        frf.frequency_grid(values=[])
    with pytest.raises(InputError, match=r"frf.frequencies.stop.*greater than start"):
        frf.frequency_grid(10.0, 10.0, 5)
    with pytest.raises(InputError, match=r"frf.frequencies.start.*log"):
        frf.frequency_grid(0.0, 10.0, 5, spacing="log")
    with pytest.raises(InputError, match=r"frf.frequencies.count.*20001 points.*limit of 10000"):
        frf.frequency_grid(1.0, 10.0, 20001)
    with pytest.raises(InputError, match=r"frf.frequencies.*points is more than the limit of 100"):
        frf.frequency_grid(1.0, 100.0, 90, clustered_about=[10.0, 20.0, 30.0], max_points=100)
    with pytest.raises(InputError, match=r"frf.frequencies.values.*>= 0"):
        frf.frequency_grid(values=[1.0, -2.0])


def test_modal_method_refuses_complex_modes():
    with pytest.raises(InputError, match="complex modes.*direct"):
        frf.modal_basis(np.array([1.0 + 2.0j]), np.ones((1, 1), complex), np.zeros(1))


def test_resonances_are_matched_one_to_one_and_not_across_a_factor_two():
    """A resonance that vanished in the other case is not paired with a neighbour that has its own partner;
    nothing farther than a factor 2 is paired."""
    ref = [{"frequency_hz": f, "magnitude": m} for f, m in ((1.61, 0.068), (2.18, 0.078), (4.95, 5.23), (40.0, 1.0))]
    other = [{"frequency_hz": f, "magnitude": m} for f, m in ((2.18, 0.077), (4.97, 5.22), (95.0, 1.0))]
    out = frf.matched_peaks(ref, other)
    assert [o["frequency_hz"] for o in out] == [None, 2.18, 4.97, None]
    assert out[2]["frequency_change_percent"] == pytest.approx((4.97 / 4.95 - 1) * 100)
    assert out[2]["magnitude_change_percent"] == pytest.approx((5.22 / 5.23 - 1) * 100)
    assert out[0]["reference_hz"] == 1.61 and out[0]["magnitude_change_percent"] is None
    assert frf.matched_peaks(ref, [])[0]["frequency_hz"] is None


def _follower_beam_case(n_modes):
    """The benchmark beam under a follower load (K + K^g + K^cor: nonsymmetric), ERD at s = 0, c-set at both
    ends, controlled; the dense general eigen solve with left modes."""
    beam = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    model = Model(beam.dofs, beam.mass, beam.stiffness, {"follower": beam.geometric_stiffness["follower"]},
                  beam.follower_correction)
    em = prepare(model, ErdSettings((0.0, 0.0, 0.0), (2, 6), [(1, 2), (11, 2)]))
    res = analyse_case(em, CaseSpec("follower", ["follower", "follower_correction"], True),
                       EigenSettings(n_modes=n_modes, method="dense"))
    return em, res


@pytest.mark.parametrize("damping", [{"structural": 0.02}, {"modal": 0.0, "structural": 0.03}])
def test_nonsymmetric_modal_with_all_modes_equals_direct(damping):
    """Follower prestress: modal superposition on the bi-orthonormal right/left modes with every mode equals
    the direct solve of the nonsymmetric system (structural damping g: exact); it is the case's solution,
    not the symmetric path's."""
    from freefree.analysis import FrfSettings, analyse_frf
    em, res = _follower_beam_case(n_modes=22)
    assert not res["symmetric"] and res.solution.left_vectors is not None
    settings = dict(frequencies={"start": 5.0, "stop": 600.0, "count": 120}, excitation=[{"dof": [11, 2]}],
                    outputs=[{"name": "tip", "dof": [11, 2], "quantity": "acceleration"},
                             {"name": "mid", "dof": [6, 2], "quantity": "displacement"}], damping=damping)
    modal = analyse_frf(em, res, FrfSettings(**settings, method="modal", residual_vectors=False))
    direct = analyse_frf(em, res, FrfSettings(**settings, method="direct"))
    assert modal["method"] == "modal" and direct["method"] == "direct"
    for om, od in zip(modal["outputs"], direct["outputs"]):
        zm = np.array(om["real"]) + 1j * np.array(om["imag"])
        zd = np.array(od["real"]) + 1j * np.array(od["imag"])
        np.testing.assert_allclose(zm, zd, rtol=1e-8, atol=1e-10 * np.abs(zd).max())


def test_nonsymmetric_truncated_modal_with_residual_flexibility_beats_plain_truncation():
    from freefree.analysis import FrfSettings, analyse_frf
    em, res = _follower_beam_case(n_modes=6)
    settings = dict(frequencies={"start": 5.0, "stop": 150.0, "count": 60}, excitation=[{"dof": [6, 2]}],
                    outputs=[{"name": "mid", "dof": [6, 2], "quantity": "displacement"}],
                    damping={"structural": 0.02})
    _, full = _follower_beam_case(n_modes=22)
    ref = analyse_frf(em, full, FrfSettings(**settings, method="direct"))["outputs"][0]
    zr = np.array(ref["real"]) + 1j * np.array(ref["imag"])
    errs = []
    for rv in (False, True):
        o = analyse_frf(em, res, FrfSettings(**settings, method="modal", residual_vectors=rv))["outputs"][0]
        errs.append(np.abs(np.array(o["real"]) + 1j * np.array(o["imag"]) - zr).max() / np.abs(zr).max())
    assert errs[1] < 0.1 * errs[0], errs
