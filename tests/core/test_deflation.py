"""Deflation of a controlled system's rigid-body modes from the sparse eigen solve (freefree.deflation),
against the same solve without it and against dense LAPACK."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.control import controlled, pendulum_control, phi_mr
from freefree.deflation import RigidDeflation
from freefree.eigen import lowest_modes


@pytest.fixture(scope="module")
def solid():
    from benchmarks.eigen_erd import erd_inputs
    from benchmarks.models import hex_block
    return prepare(*erd_inputs(hex_block(4, 4, 12)))


def _controlled(em):
    K, _ = em.stiffness(["dead"])
    phi = phi_mr(K)
    return controlled(K, pendulum_control(K, phi)), phi


@pytest.mark.parametrize("algorithm", ["arpack", "block"])
def test_deflated_solve_equals_the_undeflated_one_and_dense_lapack(solid, algorithm):
    """The controlled hex block (R = 6): with the rigid-body modes deflated, without, and by LAPACK on the
    whole pencil. The elastic eigenvalues agree to 1e-9 (the block's square section has near-double bending
    pairs split by about 1e-11, which bound the agreement); the deflated rigid modes lie at round-off and the
    residual is no larger; ARPACK makes fewer passes (the block solver's basis, sized from the modes it is
    asked for, is smaller and restarts more: about as many passes)."""
    K, phi = _controlled(solid)
    M = solid.M
    Q = np.vstack([np.eye(K.n_r), phi])
    kw = dict(lambda_rr=None, method="lanczos", algorithm=algorithm)
    plain = lowest_modes(K, M, 20, **kw)
    deflated = lowest_modes(K, M, 20, null_vectors=Q, **kw)
    dense = lowest_modes(K, M, 20, method="dense", lambda_rr=None)
    assert deflated.solver["deflated_modes"] == 6 and "deflated_modes" not in plain.solver
    for other in (plain, dense):
        np.testing.assert_allclose(deflated.eigenvalues[6:], other.eigenvalues[6:], rtol=1e-9)
    hz = np.sqrt(np.abs(deflated.eigenvalues[:6])) / (2 * np.pi)
    assert hz.max() < 1e-5 < deflated.eigenvalues[6]
    if algorithm == "arpack":
        assert deflated.solver["block_passes"] < plain.solver["block_passes"]
    assert deflated.solver["max_relative_residual"] <= max(plain.solver["max_relative_residual"], 1e-9)
    # the rigid-body modes span {I; phi_mr}, M-orthonormal, and the elastic ones are M-orthogonal to them
    V = deflated.vectors
    MV = M.matvec(V)
    np.testing.assert_allclose(V.T @ MV, np.eye(20), atol=1e-9)
    coef = np.linalg.lstsq(Q, V[:, :6], rcond=None)[0]
    assert np.abs(Q @ coef - V[:, :6]).max() < 1e-10 * np.abs(V[:, :6]).max()


def test_fewer_modes_than_rigid_ones_are_the_rayleigh_ritz_pairs(solid):
    K, phi = _controlled(solid)
    sol = lowest_modes(K, solid.M, 4, lambda_rr=None, method="lanczos", null_vectors=np.vstack([np.eye(6), phi]))
    assert sol.eigenvalues.shape == (4,) and sol.vectors.shape[1] == 4
    assert np.abs(sol.eigenvalues).max() < 1e-6 and sol.solver["block_passes"] == 0


def test_vectors_that_are_not_null_vectors_are_not_deflated(solid):
    """Uncontrolled, {I; phi_mr} carry the pendulum stiffness (K_rr + K_rm phi_mr != 0): no deflation, and
    analyse_case offers none."""
    K, _ = solid.stiffness(["dead"])
    Q = np.vstack([np.eye(6), phi_mr(K)])
    assert RigidDeflation.of(K, solid.M, Q) is None
    assert RigidDeflation.of(K, solid.M, np.zeros((K.shape[0], 2))) is None      # not M-independent
    r = analyse_case(solid, CaseSpec("c", ["dead"], False), EigenSettings(n_modes=12, method="lanczos"))
    assert "deflated_modes" not in r["solver"] and r["modes"][0]["unstable"]


def test_a_controlled_case_deflates_on_the_job_path(solid):
    r = analyse_case(solid, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=12, method="lanczos"))
    assert r["solver"]["deflated_modes"] == 6
    assert [m["type"] for m in r["modes"]][:7] == ["rigid"] * 6 + ["elastic"]
    assert r["max_rigid_frequency_hz"] < 1e-5
