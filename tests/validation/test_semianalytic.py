"""Semi-analytical sine-series beam benchmarks (docs/method.md section 8)."""
import doctest

import numpy as np
import pytest
from scipy.linalg import eigh

from freefree.validation import semianalytic as sa
from freefree.validation.semianalytic import beam_series, control_stiffness_series

BEAM = dict(length=1.0, mu=10.0, EI=1000.0)
N_COMP = -2000.0  # 2000 N compression, signed


def rounded(r):
    return [round(float(f), 2) for f in r.frequencies_hz]


def test_doctests():
    assert doctest.testmod(sa).failed == 0


@pytest.mark.parametrize("cset", ["ends", "clamped"])
def test_closed_form_matrices_match_quadrature(cset):
    """M_ij = mu int phi_i phi_j, K_ij = beta int phi_i'' phi_j'' + N int phi_i' phi_j' (+ C on the controlled
    rotation), with phi = (1, s, sin k_n s) for (Y, theta, A) and (1, s, sin k_n s - k_n s) for (Y, Psi, A)."""
    l, mu, EI, N, C, K = 1.3, 7.0, 900.0, -1500.0, 321.0, 6
    s, wq = np.polynomial.legendre.leggauss(80)
    s, wq = l / 2 * (s + 1), l / 2 * wq
    k = np.arange(1, K + 1)[:, None] * np.pi / l
    shift = k if cset == "clamped" else 0 * k
    phi = np.vstack([np.ones_like(s), s, np.sin(k * s) - shift * s])
    dphi = np.vstack([0 * s, np.ones_like(s), k * np.cos(k * s) - shift])
    ddphi = np.vstack([0 * s, 0 * s, -k**2 * np.sin(k * s)])
    Mq = mu * (phi * wq) @ phi.T
    Kq = EI * (ddphi * wq) @ ddphi.T + N * (dphi * wq) @ dphi.T
    Kq[1, 1] += C
    if cset == "ends":
        M, Ks = sa._ends_matrices(l, mu, EI, N, K)
        Ks[1, 1] += C
    else:
        M, Ks = sa._clamped_matrices(l, mu, EI, N, C, K)
    np.testing.assert_allclose(M, Mq, rtol=1e-12, atol=1e-12 * np.abs(Mq).max())
    np.testing.assert_allclose(Ks, Kq, rtol=1e-12, atol=1e-12 * np.abs(Kq).max())


def test_benchmark1_no_load():
    r = beam_series(**BEAM, axial_force=0.0)
    assert rounded(r) == [0, 0, 35.61, 98.16, 192.42, 318.09, 475.17, 663.66]
    assert not r.unstable.any() and r.control_stiffness == 0.0 and r.n_terms == 120


def test_benchmark1_compression_no_control():
    r = beam_series(**BEAM, axial_force=N_COMP)
    assert rounded(r) == [7.84, 0, 31.88, 95.30, 189.95, 315.81, 473.02, 661.60]
    assert r.unstable.tolist() == [True] + [False] * 7


def test_benchmark1_compression_control():
    r = beam_series(**BEAM, axial_force=N_COMP, control=True)
    assert rounded(r) == [0, 0, 31.88, 95.72, 189.95, 315.94, 473.02, 661.66]
    assert not r.unstable.any()
    assert r.control_stiffness == pytest.approx(2000.0, rel=1e-6)
    assert np.all(np.abs(r.eigenvalues[:2]) < 1e-6)


def test_pendulum_eigenvalue_near_but_below_rigid_value():
    rigid = 12 * N_COMP / (BEAM["mu"] * BEAM["length"] ** 2)  # -2400 rad^2/s^2
    lam = beam_series(**BEAM, axial_force=N_COMP).eigenvalues[0]
    assert 1.02 * rigid < lam < rigid


def test_first_free_free_frequency_closed_form():
    exact = 4.7300408**2 * np.sqrt(BEAM["EI"] / (BEAM["mu"] * BEAM["length"] ** 4)) / (2 * np.pi)
    assert beam_series(**BEAM).frequencies_hz[2] == pytest.approx(exact, abs=1e-4)


def schur_control_stiffness(M, K):
    """C* = -(K_tt - K_tA K_AA^-1 K_At) of uncontrolled matrices in (Y, theta-or-Psi, A) coordinates."""
    return -(K[1, 1] - K[1, 2:] @ np.linalg.solve(K[2:, 2:], K[2:, 1]))


def test_benchmark1_control_stiffness_root_vs_schur():
    C = control_stiffness_series(**BEAM, axial_force=N_COMP, cset="ends", n_terms=120)
    M, K = sa._ends_matrices(1.0, 10.0, 1000.0, N_COMP, 120)
    assert C == pytest.approx(schur_control_stiffness(M, K), rel=1e-9)
    assert C == pytest.approx(-N_COMP * BEAM["length"], rel=1e-9)


@pytest.mark.parametrize("n_terms", [30, 120])
def test_benchmark2_control_stiffness_root_vs_schur(n_terms):
    l, EI, N = BEAM["length"], BEAM["EI"], N_COMP
    C = control_stiffness_series(**BEAM, axial_force=N, cset="clamped", n_terms=n_terms)
    M, K = sa._clamped_matrices(l, BEAM["mu"], EI, N, 0.0, n_terms)
    assert C == pytest.approx(schur_control_stiffness(M, K), rel=1e-9)
    k = np.arange(1, n_terms + 1) * np.pi / l  # Sherman-Morrison form of the same Schur complement
    assert C == pytest.approx(-N * l / (1 + N * l * np.sum(2 / (l * (EI * k**2 + N)))), rel=1e-9)
    r = beam_series(**BEAM, axial_force=N, cset="clamped", control=True, n_terms=n_terms)
    assert r.control_stiffness == C
    assert np.all(np.abs(r.eigenvalues[:2]) < 1e-6) and not r.unstable.any()


@pytest.mark.parametrize("N", [0.0, N_COMP])
def test_benchmark2_uncontrolled_equals_benchmark1(N):
    r1 = beam_series(**BEAM, axial_force=N)
    r2 = beam_series(**BEAM, axial_force=N, cset="clamped")
    np.testing.assert_allclose(r2.eigenvalues, r1.eigenvalues, rtol=1e-9, atol=1e-8)
    # Directly on the substituted (Y, Psi, A) matrices (small K: M' is badly conditioned for large K).
    K = 12
    lam1 = eigh(*reversed(sa._ends_matrices(1.0, 10.0, 1000.0, N, K)), eigvals_only=True)
    lam2 = eigh(*reversed(sa._clamped_matrices(1.0, 10.0, 1000.0, N, 0.0, K)), eigvals_only=True)
    np.testing.assert_allclose(lam2, lam1, rtol=1e-7, atol=1e-5)


def test_benchmark2_congruence_with_solved_form():
    """K' = T'(K + C g g')T, M' = T'MT with g = (0, 1, k_n): the solved form has the same eigenvalues."""
    K, C = 10, 777.0
    M1, K1 = sa._solve_matrices(1.0, 10.0, 1000.0, N_COMP, "clamped", C, K)
    M2, K2 = sa._clamped_matrices(1.0, 10.0, 1000.0, N_COMP, C, K)
    T = np.eye(K + 2)
    T[1, 2:] = -np.arange(1, K + 1) * np.pi
    np.testing.assert_allclose(T.T @ M1 @ T, M2, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(T.T @ K1 @ T, K2, rtol=1e-12, atol=1e-6)


def test_benchmark2_no_load_needs_no_control():
    r = beam_series(**BEAM, axial_force=0.0, cset="clamped", control=True)
    assert abs(r.control_stiffness) < 1e-9
    assert rounded(r) == rounded(beam_series(**BEAM, axial_force=0.0))


def test_benchmark2_local_sensing_stiffens_elastic_modes():
    r1 = beam_series(**BEAM, axial_force=N_COMP, control=True)
    r2 = beam_series(**BEAM, axial_force=N_COMP, cset="clamped", control=True)
    assert r2.control_stiffness > r1.control_stiffness
    assert r2.frequencies_hz[2] > r1.frequencies_hz[2] + 1.0


@pytest.mark.parametrize("cset,N,control", [("ends", 0.0, False), ("ends", N_COMP, False), ("ends", N_COMP, True),
                                            ("clamped", N_COMP, False), ("clamped", N_COMP, True)])
def test_default_n_terms_converged(cset, N, control):
    r = beam_series(**BEAM, axial_force=N, cset=cset, control=control)
    r2 = beam_series(**BEAM, axial_force=N, cset=cset, control=control, n_terms=2 * r.n_terms)
    assert np.max(np.abs(r.frequencies_hz - r2.frequencies_hz)) < 0.005


def test_bad_input():
    with pytest.raises(ValueError, match="cset"):
        beam_series(cset="free")
    with pytest.raises(ValueError, match="n_modes"):
        beam_series(n_terms=4, n_modes=7)
