"""Pendulum-mode control: force vs strain-energy method, and the closed forms of docs/method.md 6 and 8."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.builders.beam2d import planar_beam
from freefree.builders.beam3d import beam3d
from freefree.control import phi_mr, pendulum_control

ENDS = [(1, 2), (11, 2)]
CLAMPED = [(1, 2), (1, 6)]


def beam_K(model, cset, prestress=("dead",)):
    em = prepare(model, ErdSettings((0, 0, 0), (2, 6), cset))
    return em.stiffness(list(prestress))[0]


def test_residual_moment_is_minus_N_l_and_C_is_2000(paper_model):
    K = beam_K(paper_model, ENDS)
    assert K.rr[1, 1] == pytest.approx(-2000.0, rel=1e-12)          # alpha = -N l
    c = pendulum_control(K, phi_mr(K))
    assert c.moment_stiffness[1, 1] == pytest.approx(2000.0, rel=1e-9)
    assert abs(c.krr_after[1, 1]) < 1e-6                             # alpha' = 0
    assert np.abs(c.moment_stiffness[0]).max() < 1e-6                # only the rotation block


@pytest.mark.parametrize("cset", [ENDS, CLAMPED, [(1, 2), (6, 2), (11, 2)]])
def test_force_and_strain_energy_methods_agree(paper_model, cset):
    K = beam_K(paper_model, cset)
    c = pendulum_control(K, phi_mr(K))
    assert c.methods_relative_difference < 1e-9
    np.testing.assert_allclose(c.krr_after_force, c.krr_after_strain_energy, rtol=1e-9,
                               atol=1e-9 * np.abs(c.krr_after_force).max())


def test_strain_energy_before_control_is_half_the_rigid_reaction(paper_model):
    K = beam_K(paper_model, ENDS)
    c = pendulum_control(K, phi_mr(K))
    # 1/2 [I phi'] K [I; phi] = 1/2 (K_rr - K_rr') for the symmetric case
    np.testing.assert_allclose(c.strain_energy_before, 0.5 * (c.krr_before - c.krr_after), atol=1e-8)
    assert c.strain_energy_before[1, 1] == pytest.approx(-1000.0, rel=1e-9)


def clamped_control_closed_form(N, EI, l):
    """Benchmark 2 control stiffness for the continuous beam (Sherman-Morrison sum of the sine series,
    summed in closed form with sum 1/(n^2 - a^2) = 1/(2a^2) - pi cot(pi a)/(2a))."""
    P = N                                     # compression
    a = np.sqrt(P * l**2 / (EI * np.pi**2))
    s = l**2 / (EI * np.pi**2) * (1 / (2 * a**2) - np.pi / np.tan(np.pi * a) / (2 * a))
    Nsigned = -P
    return -Nsigned * l / (1 + Nsigned * l * 2 / l * s)


def test_clamped_control_stiffness_converges_to_the_continuous_value():
    exact = clamped_control_closed_form(2000.0, 1000.0, 1.0)
    assert exact == pytest.approx(8957.8, abs=0.05)
    b = planar_beam(n_elements=40, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    model = Model(b.dofs, b.mass, b.stiffness, {"dead": b.geometric_stiffness["dead"]})
    K = prepare(model, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (1, 6)])).stiffness(["dead"])[0]
    c = pendulum_control(K, phi_mr(K))
    assert c.moment_stiffness[1, 1] == pytest.approx(exact, rel=1e-6)


def test_follower_correction_removes_the_residual_and_needs_no_control():
    nodes = np.column_stack([np.zeros(6), np.zeros(6), np.linspace(0, 5, 6)])
    b = beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.01, Iy=2e-5, Iz=2e-5, J=4e-5, mass_per_length=27.0,
               compression=5e3)
    model = Model(b.dofs, b.mass, b.stiffness, {"follower": b.geometric_stiffness["follower"]},
                  b.follower_correction)
    cset = [(1, 1), (1, 2), (1, 3), (1, 6), (6, 1), (6, 2)]
    em = prepare(model, ErdSettings((0, 0, 0), (1, 2, 3, 4, 5, 6), cset))
    Kg, asym_g = em.stiffness(["follower"])
    assert Kg.rr[3, 3] == pytest.approx(-5e3 * 5, rel=1e-9) and Kg.rr[4, 4] == pytest.approx(-5e3 * 5, rel=1e-9)
    Kf, asym_f = em.stiffness(["follower", "follower_correction"])
    assert asym_f > 1e-6                                   # open structure: nonsymmetric
    c = pendulum_control(Kf, phi_mr(Kf, symmetric=False))
    assert np.abs(c.moment_stiffness).max() < 1e-6 * 5e3 * 5
    r = analyse_case(em, CaseSpec("follower", ["follower", "follower_correction"], False),
                     EigenSettings(n_modes=8))
    assert r["symmetric"] is False and r["solver"]["method"] == "dense-general"
    assert all(np.linalg.norm(list(v)) < 1e-6 for v in [r["residual"]["force_norm"].values()])
    assert [m["type"] for m in r["modes"][:6]] == ["rigid"] * 6
