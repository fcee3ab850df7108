"""Block Krylov-Schur against closed forms and against ARPACK (scipy eigsh) on the same operator."""
import numpy as np
import pytest
import scipy.sparse as sp

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.eigen import lowest_modes
from freefree.errors import SolverError
from freefree.krylov import block_krylov_schur


def test_repeated_eigenvalue_gets_independent_vectors():
    """Six equal eigenvalues (a free body's rigid modes under shift-invert) and a block of 8."""
    lam = np.concatenate([np.zeros(6), np.arange(1.0, 295.0)])
    r = block_krylov_schur(lambda V: V / (lam[:, None] + 1.0), lam.size, 9, hermitian=True, block=8)
    np.testing.assert_allclose(1.0 / r.values - 1.0, [0, 0, 0, 0, 0, 0, 1, 2, 3], atol=1e-10)
    X = r.vectors[:6]
    assert np.linalg.matrix_rank(r.vectors[:, :6], tol=1e-8) == 6
    assert np.abs(r.vectors[6:, :6]).max() < 1e-8 and X.shape == (6, 9)


def test_a_krylov_space_that_closes_is_completed():
    """An operator with only 3 distinct eigenvalues: the space closes after one block, lost directions
    are replaced by random ones, and the answer is still the right one."""
    d = np.repeat([4.0, 2.0, 1.0], [2, 3, 195])
    r = block_krylov_schur(lambda V: d[:, None] * V, d.size, 5, hermitian=True, block=4)
    np.testing.assert_allclose(r.values, [4, 4, 2, 2, 2], rtol=1e-12)


def test_nonsymmetric_complex_pairs_against_numpy():
    rng = np.random.default_rng(4)
    n = 300
    A = np.diag(np.arange(1.0, n + 1.0)) + 0.3 * np.triu(rng.standard_normal((n, n)), 1)
    A[0, 1], A[1, 0] = 3.0, -3.0                     # a complex pair at the bottom
    C = np.linalg.inv(A)
    r = block_krylov_schur(lambda V: C @ V, n, 6, hermitian=False)
    ref = np.linalg.eigvals(A)
    ref = ref[np.argsort(np.abs(ref))][:6]
    np.testing.assert_allclose(np.sort_complex(1.0 / r.values), np.sort_complex(ref), rtol=1e-9)
    np.testing.assert_allclose(C @ r.vectors, r.vectors * r.values, atol=1e-10 * np.abs(r.values).max())


def test_too_small_an_operator_is_refused():
    with pytest.raises(SolverError, match="need 1 <= k < n"):
        block_krylov_schur(lambda V: V, 5, 5, hermitian=True)


def test_block_equals_arpack_on_a_solid_with_pendulum_modes():
    """The 3D hex block with dead-load prestress (two pendulum modes), uncontrolled and controlled: the block
    solver and ARPACK on the same bordered operator give the same modes; the block solver makes fewer
    passes over the factor."""
    from benchmarks.eigen_erd import erd_inputs
    from benchmarks.models import hex_block
    em = prepare(*erd_inputs(hex_block(4, 4, 12)))
    for control in (False, True):
        case = CaseSpec("c", ["dead"], control)
        got = {alg: analyse_case(em, case, EigenSettings(n_modes=20, method="lanczos", algorithm=alg))
               for alg in ("block", "arpack")}
        lam = {a: np.array([m["eigenvalue"] for m in g["modes"]]) for a, g in got.items()}
        np.testing.assert_allclose(lam["block"], lam["arpack"], rtol=1e-9, atol=1e-6)
        assert got["block"]["solver"]["block_passes"] < got["arpack"]["solver"]["block_passes"] / 3
        assert got["block"]["solver"]["max_relative_residual"] < 1e-7
        assert [m["unstable"] for m in got["block"]["modes"]][:2] == [not control, not control]
        for key in ("factor_seconds", "block_passes", "solve_seconds", "orthogonalization_seconds"):
            assert got["block"]["solver"][key] >= 0
