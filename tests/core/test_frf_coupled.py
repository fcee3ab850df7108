"""Modal equations coupled by a viscous damping (freefree.frf.coupled) against independent references: a dense
solve per frequency written out here, the direct FRF of the beam with a dashpot; the fallback of a nearly
defective case, the singular grid frequency, the choice of the solver."""
import numpy as np
import pytest

from freefree.errors import InputError
from freefree.frf import coupled
from freefree.frf.modal import ModalBasis, ModalResponse

TWO_PI = 2 * np.pi


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def dense_solve(lam_c, c, C_off, p, w):
    """(diag(lam_c) - w^2 I + i w (diag(c) + C_off)) eta = p, one frequency at a time."""
    C = C_off + np.diag(c)
    return np.stack([np.linalg.solve(np.diag(lam_c - wk**2) + 1j * wk * C, p) for wk in w], axis=1)


def random_modes(seed=1, n_uncoupled_rigid=4, n_coupled_rigid=2, n_uncoupled=5, n_coupled=30):
    """Modal terms: rigid modes (lambda = 0, c = 0) with zero rows of C_off, rigid modes (lambda ~ 1e-14) and
    elastic ones coupled by a symmetric PSD C_off, elastic modes left uncoupled. Returns lam, zeta, C_off, p,
    the mask of the coupled modes and that of the coupled rigid ones."""
    rng = np.random.default_rng(seed)
    n_el = n_uncoupled + n_coupled
    lam = np.concatenate([np.zeros(n_uncoupled_rigid), rng.uniform(-1, 1, n_coupled_rigid) * 1e-14,
                          (TWO_PI * np.sort(rng.uniform(2.0, 200.0, n_el))) ** 2])
    zeta = np.concatenate([np.zeros(n_uncoupled_rigid + n_coupled_rigid), rng.uniform(0.005, 0.03, n_el)])
    n = lam.size
    is_coupled = np.zeros(n, bool)
    is_coupled[n_uncoupled_rigid:n_uncoupled_rigid + n_coupled_rigid] = True
    is_coupled[rng.permutation(np.arange(n_uncoupled_rigid + n_coupled_rigid, n))[:n_coupled]] = True
    B = np.zeros((n, 8))
    B[is_coupled] = rng.standard_normal((is_coupled.sum(), 8))
    C = B @ B.T                                          # symmetric PSD, zero rows and columns off the coupled set
    p = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    rigid = is_coupled & (np.arange(n) < n_uncoupled_rigid + n_coupled_rigid)
    return lam, zeta, C, p, is_coupled, rigid


def response(lam, zeta, C, p, freqs, g, method):
    """ModalResponse on unit-vector modes: c = 2 zeta w plus diag(C), C_off = C - diag(C)."""
    basis = ModalBasis(lam, np.eye(lam.size), zeta, lam.size, 0)
    d = np.diag(C).copy()
    return ModalResponse(basis, p, freqs, g, C - np.diag(d), d, {}, coupled_method=method)


@pytest.mark.parametrize("g", [0.0, 0.03])
def test_state_space_equals_the_dense_solve_per_frequency(g):
    lam, zeta, C, p, is_coupled, rigid = random_modes()
    f = np.linspace(0.5, 250.0, 300)
    resp = response(lam, zeta, C, p, f, g, "state-space eigen")
    eta = resp.coordinates()
    lam_c, c = lam * (1 + 1j * g), 2 * zeta * np.sqrt(np.abs(lam)) + np.diag(C)
    ref = dense_solve(lam_c, c, C - np.diag(np.diag(C)), p, TWO_PI * f)
    assert rel(eta, ref) < 1e-10
    old = response(lam, zeta, C, p, f, g, "per-frequency")
    assert rel(eta, old.coordinates()) < 1e-10
    assert rel(old.coordinates(), ref) < 1e-12
    assert resp.info["coupled_solver"] == "state-space eigen" and old.info["coupled_solver"] == "per-frequency"
    assert resp.info["coupled_modes"] == is_coupled.sum() == 32
    assert resp.info["coupled_rigid_modes"] == rigid.sum() == 2            # by the Schur complement
    assert resp.info["coupled_check_rel_diff"] < 1e-10
    # the reduction is made once: a grid in two calls gives the same coordinates
    halves = np.hstack([resp.coordinates(f[:123]), resp.coordinates(f[123:])])
    assert rel(halves, eta) < 1e-14


def test_auto_takes_the_state_space_route_on_a_long_grid_only():
    lam, zeta, C, p, _, _ = random_modes(seed=2)
    short = np.linspace(1.0, 250.0, coupled.EIGEN_COST_SOLVES[False] - 1)
    long_ = np.linspace(1.0, 250.0, coupled.EIGEN_COST_SOLVES[False])
    a, b = response(lam, zeta, C, p, short, 0.0, "auto"), response(lam, zeta, C, p, long_, 0.0, "auto")
    a.coordinates(), b.coordinates()
    assert a.info["coupled_solver"] == "per-frequency" and "fewer frequencies" in a.info["coupled_solver_reason"]
    assert b.info["coupled_solver"] == "state-space eigen"
    c = response(lam, zeta, C, p, long_, 0.02, "auto")          # complex state matrix: dearer eigendecomposition
    c.coordinates()
    assert c.info["coupled_solver"] == "per-frequency"
    for r in (a, b, c):
        lam_c, cc = lam * (1 + 1j * r.structural_g), 2 * zeta * np.sqrt(np.abs(lam)) + np.diag(C)
        assert rel(r.coordinates(), dense_solve(lam_c, cc, C - np.diag(np.diag(C)), p, TWO_PI * r.freqs_hz)) < 1e-10
    with pytest.raises(InputError, match="frf.coupled_solver: expected one of"):
        response(lam, zeta, C, p, short, 0.0, "hessenberg").coordinates()


def test_nearly_defective_case_falls_back_to_the_dense_solve():
    """Three equal modes at 0.5 Hz, critically damped (c^2 = 4 lambda: a defective first-order block),
    weakly coupled: the eigenvectors are nearly parallel and the check sends the grid per frequency."""
    rng = np.random.default_rng(3)
    n = 12
    wn = TWO_PI * 0.5
    lam = (TWO_PI * np.linspace(5, 60, n)) ** 2
    lam[:3] = wn**2
    c = 2 * 0.02 * np.sqrt(lam)
    c[:3] = 2 * wn
    B = rng.standard_normal((n, 3)) * 1e-6
    C_off = B @ B.T
    C_off -= np.diag(np.diag(C_off))
    p = rng.standard_normal(n)
    w = TWO_PI * np.linspace(0.0, 80, 200)
    s = coupled.coupled_solver(lam.astype(complex), c, C_off, p, w, solver="state-space eigen")
    assert s.info["coupled_solver"] == "per-frequency"
    assert s.info["coupled_check_rel_diff"] > coupled.CHECK_TOL
    assert "check failed" in s.info["coupled_solver_reason"]
    assert rel(s.coordinates(w), dense_solve(lam, c, C_off, p, w)) < 1e-12


@pytest.mark.parametrize("method", ["auto", "state-space eigen", "per-frequency"])
@pytest.mark.parametrize("rigid_coupled", [False, True])
def test_singular_at_a_grid_frequency_is_the_same_input_error(method, rigid_coupled):
    """0 Hz on the grid with a rigid mode of lambda = 0 exactly, uncoupled or coupled: the system is singular
    there, as the dense solve per frequency says."""
    lam, zeta, C, p, _, _ = random_modes(seed=4, n_coupled_rigid=1)
    if rigid_coupled:
        lam[4] = 0.0                                    # the coupled rigid mode, exactly rigid
        lam[:4] = 1.0                                   # and the uncoupled ones elastic
    f = np.linspace(0.0, 250.0, 200)
    lam_c, c = lam.astype(complex), 2 * zeta * np.sqrt(np.abs(lam)) + np.diag(C)
    with pytest.raises(InputError) as old:
        coupled.per_frequency(lam_c, c, C - np.diag(np.diag(C)), p, TWO_PI * f)
    message = "frf.frequencies: the coupled modal equations are singular at a frequency of the grid"
    assert str(old.value).startswith(message)
    with pytest.raises(InputError, match=message + r" \(0\.\.[0-9.]+ Hz\), e.g. 0 Hz with rigid modes"):
        response(lam, zeta, C, p, f, 0.0, method).coordinates()
    # without 0 Hz the same modes solve, and agree with the dense solve
    r = response(lam, zeta, C, p, f[1:], 0.0, method)
    assert rel(r.coordinates(), dense_solve(lam_c, c, C - np.diag(np.diag(C)), p, TWO_PI * f[1:])) < 1e-10
