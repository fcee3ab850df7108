"""Eigen solves: dense vs Lanczos vs closed form, Sturm-checked shift, effective mass completeness."""
import numpy as np
import pytest
import scipy.linalg as la

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.builders.beam2d import planar_beam
from freefree.eigen import lowest_modes
from freefree.errors import InputError
from freefree.factor import available_backends

from ..conftest import hz

ENDS = [(1, 2), (11, 2)]


def beam_model(n_el=40, compression=2000.0):
    b = planar_beam(n_elements=n_el, length=1.0, mass_per_length=10.0, EI=1000.0, compression=compression)
    return Model(b.dofs, b.mass, b.stiffness, {"dead": b.geometric_stiffness["dead"]})


def test_free_free_beam_against_euler_bernoulli():
    em = prepare(beam_model(60, 0.0), ErdSettings((0, 0, 0), (2, 6), [(1, 2), (61, 2)]))
    r = analyse_case(em, CaseSpec("unloaded", [], False), EigenSettings(n_modes=4))
    beta_l = np.array([4.7300408, 7.8532046])
    exact = beta_l**2 * np.sqrt(1000.0 / 10.0) / (2 * np.pi)
    np.testing.assert_allclose(hz(r)[2:4], exact, rtol=1e-5)
    assert [m["type"] for m in r["modes"]] == ["rigid", "rigid", "elastic", "elastic"]


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "dense"])
@pytest.mark.parametrize("control", [False, True])
def test_lanczos_equals_dense(backend, control):
    em = prepare(beam_model(80), ErdSettings((0, 0, 0), (2, 6), [(1, 2), (81, 2)]))
    dense = analyse_case(em, CaseSpec("c", ["dead"], control), EigenSettings(n_modes=10, method="dense"))
    lanc = analyse_case(em, CaseSpec("c", ["dead"], control),
                        EigenSettings(n_modes=10, method="lanczos", backend=backend))
    lam_d = np.array([m["eigenvalue"] for m in dense["modes"]])
    lam_l = np.array([m["eigenvalue"] for m in lanc["modes"]])
    np.testing.assert_allclose(lam_l, lam_d, rtol=1e-9, atol=1e-6)
    assert lanc["solver"]["backend"] == backend
    assert lanc["solver"]["n_negative_pivots"] == 0
    # controlled: one factorization of K_mm - sigma M_mm serves phi_mr, control and Lanczos
    assert lanc["solver"]["factorizations"] == (1 if control else 2)
    if control:
        np.testing.assert_allclose(lanc["control"]["moment_stiffness"], dense["control"]["moment_stiffness"],
                                   rtol=1e-9, atol=1e-9)
    assert lanc["solver"]["max_relative_residual"] < 1e-6   # rigid modes: eps ||K|| / |sigma|


def test_uncontrolled_pendulum_mode_is_found_below_zero_and_flagged(paper_model):
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    r = analyse_case(em, CaseSpec("dead", ["dead"], False), EigenSettings(n_modes=8))
    first = r["modes"][0]
    assert first["unstable"] and first["type"] == "unstable"
    assert first["eigenvalue"] < -2400.0                        # below the rigid-beam value 12 N/(m l)
    assert r["rigid_subspace_eigenvalues"][0] == pytest.approx(-2400.0, rel=1e-9)  # Rayleigh-Ritz bound
    assert r["solver"]["shift"] < first["eigenvalue"]
    # all eigenvalues from a full dense solve: the lowest is the one found
    K = em.stiffness(["dead"])[0].to_dense()
    w = la.eigh(0.5 * (K + K.T), em.M.to_dense(), eigvals_only=True)
    assert first["eigenvalue"] == pytest.approx(w[0], rel=1e-9)


def test_shift_is_lowered_when_a_pivot_is_negative(paper_model):
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    K = em.stiffness(["dead"])[0]
    for method in ("dense", "lanczos"):
        sol = lowest_modes(K, em.M, 6, shift=-100.0, method=method, backend="superlu")  # above -2426
        assert sol.solver["shift_retries"] >= 1 and sol.solver["shift"] < sol.eigenvalues[0]
        assert sol.eigenvalues[0] == pytest.approx(-(2 * np.pi * 7.836) ** 2, rel=1e-3)


def test_effective_masses_sum_to_the_rigid_body_mass(paper_model):
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    n = em.M.shape[0]
    r = analyse_case(em, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=n, method="dense"))
    total = {k: sum(m["effective_mass"][k] for m in r["modes"]) for k in ("2", "6")}
    assert total["2"] == pytest.approx(10.0, rel=1e-9)             # total mass
    assert total["6"] == pytest.approx(10.0 / 3.0, rel=1e-9)       # m l^2 / 3 about the end


def test_controlled_rigid_modes_are_rigid_rotations(paper_model):
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    dofs = [(g, 2) for g in range(1, 12)]
    r = analyse_case(em, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=3, shape_dofs=dofs))
    shapes = np.array(r["mode_shapes"]["values"])        # modes x DOF, absolute
    x = np.linspace(0, 1, 11)
    for k in (0, 1):                                      # rigid modes: straight lines a + b x
        coef = np.polyfit(x, shapes[k], 1)
        np.testing.assert_allclose(np.polyval(coef, x), shapes[k], atol=1e-6 * np.abs(shapes[k]).max())


def test_too_many_modes_is_an_error(paper_model):
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    with pytest.raises(InputError, match="n_modes = 50 is more than the 22 DOF"):
        analyse_case(em, CaseSpec("c", [], False), EigenSettings(n_modes=50))


def beam_with_slosh_mass(k_f=50.0, m_f=1.0):
    """The paper's beam with a soft spring-mass (a 'fluid' DOF, grid 100) hung on grid 6 laterally."""
    import scipy.sparse as sp
    from freefree.dofsets import DofTable
    b = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=0.0)
    n = b.dofs.size
    dofs = DofTable(list(b.dofs.grid) + [100], list(b.dofs.component) + [2],
                    np.vstack([b.dofs.xyz, [[0.5, 0.0, 0.0]]]))
    M = sp.block_diag([b.mass, sp.csr_matrix([[m_f]])]).tolil()
    K = sp.block_diag([b.stiffness, sp.csr_matrix([[0.0]])]).tolil()
    j = b.dofs.index(6, 2)
    K[j, j] += k_f
    K[n, n] += k_f
    K[j, n] -= k_f
    K[n, j] -= k_f
    return Model(dofs, M.tocsr(), K.tocsr(), fluid_set=[(100, 2)])


def test_modes_are_typed_fluid_or_structural_by_kinetic_energy():
    model = beam_with_slosh_mass()
    em = prepare(model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    r = analyse_case(em, CaseSpec("c", [], False), EigenSettings(n_modes=5))
    types = [m["type"] for m in r["modes"]]
    assert types == ["rigid", "rigid", "fluid", "structural", "structural"]
    slosh = r["modes"][2]
    # a soft spring on a heavy beam: nearly the fixed-base frequency sqrt(k/m_f (1 + m_f/m_beam_eff))
    assert 0.95 < slosh["frequency_hz"] / (np.sqrt(50.0 / 1.0) / (2 * np.pi)) < 1.1
    assert slosh["fluid_energy_fraction"] > 0.9
    assert all(m["fluid_energy_fraction"] < 0.1 for m in r["modes"][3:])


@pytest.mark.parametrize("dense", [("mass",), ("mass", "stiffness", "kg")])
def test_dense_and_mixed_inputs_go_through_every_path(dense):
    """An .npy (dense) matrix beside .mtx (sparse) ones, or all dense, on the dense and the Lanczos path."""
    b = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    pick = {"mass": b.mass, "stiffness": b.stiffness, "kg": b.geometric_stiffness["dead"]}
    pick = {k: (v.toarray() if k in dense else v) for k, v in pick.items()}
    em = prepare(Model(b.dofs, pick["mass"], pick["stiffness"], {"dead": pick["kg"]}), ErdSettings((0, 0, 0), (2, 6), ENDS))
    got = [hz(analyse_case(em, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=6, method=m))) for m in ("dense", "lanczos")]
    np.testing.assert_allclose(got[0][2:], got[1][2:], rtol=1e-9)
    np.testing.assert_allclose(got[0][2:4], [31.8775, 95.7474], atol=1e-3)


def test_nonsymmetric_modes_without_left_vectors_are_the_same_modes(paper_model):
    """left_vectors=False skips the left modes (no modal FRF follows): the eigenvalues and right modes are
    those of the full solve, the solver record says so, and a modal FRF on it is refused, not guessed."""
    from freefree.analysis import FrfSettings, analyse_frf
    em = prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), ENDS))
    case = CaseSpec("f", ["dead", "follower_correction"], True)
    full = analyse_case(em, case, EigenSettings(n_modes=8, method="dense"))
    right = analyse_case(em, case, EigenSettings(n_modes=8, method="dense", left_vectors=False))
    assert not right["symmetric"] and right.solution.left_vectors is None
    assert full.solution.left_vectors is not None
    np.testing.assert_allclose(right.solution.eigenvalues, full.solution.eigenvalues, rtol=1e-10, atol=1e-8)
    va, vb = full.solution.vectors[:, 2:], right.solution.vectors[:, 2:]
    mac = np.abs(np.einsum("ij,ij->j", va.conj(), vb)) ** 2 / (np.einsum("ij,ij->j", va.conj(), va).real
                                                              * np.einsum("ij,ij->j", vb.conj(), vb).real)
    np.testing.assert_allclose(mac, 1.0, atol=1e-9)
    assert "not computed" in right["solver"]["left_vectors"]
    with pytest.raises(InputError, match="needs its left modes .*not computed"):
        analyse_frf(em, right, FrfSettings(frequencies={"start": 5.0, "stop": 50.0, "count": 5},
                                           excitation=[{"dof": [11, 2]}], outputs=[{"name": "t", "dof": [11, 2]}],
                                           damping={"modal": 0.01}, method="modal"))
