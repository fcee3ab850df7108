"""Block Krylov-Schur against closed forms and against ARPACK (scipy eigsh) on the same operator."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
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
        # rtol 1e-8: the block's square section has near-double bending modes (split by 4e-12), which each
        # solver resolves only to its own residual
        np.testing.assert_allclose(lam["block"], lam["arpack"], rtol=1e-8, atol=1e-6)
        # (controlled, both solve for the 14 elastic modes alone: the rigid-body ones are deflated)
        assert got["block"]["solver"]["block_passes"] < got["arpack"]["solver"]["block_passes"] / (2 if control else 3)
        assert all(g["solver"].get("deflated_modes") == (6 if control else None) for g in got.values())
        assert got["block"]["solver"]["max_relative_residual"] < 1e-7
        assert [m["unstable"] for m in got["block"]["modes"]][:2] == [not control, not control]
        for key in ("factor_seconds", "block_passes", "solve_seconds", "orthogonalization_seconds"):
            assert got["block"]["solver"][key] >= 0


def test_near_double_pair_blocks_satisfy_the_projected_relation():
    """A real matrix read as self-adjoint: a complex pair gives [y_re y_im] and a 2 x 2 block T with
    H Y = Y T, also when completed through locked columns."""
    from freefree.krylov import _ritz, _ritz_locked
    H = np.random.default_rng(0).standard_normal((6, 6))
    _, Y, T = _ritz(H, True)
    assert np.abs(T - np.diag(np.diag(T))).max() > 0.1           # the case has a pair
    np.testing.assert_allclose(H @ Y - Y @ T, 0, atol=1e-12)
    H = np.triu(np.random.default_rng(1).standard_normal((8, 8)))
    H[4:, 4:] = np.random.default_rng(2).standard_normal((4, 4))
    _, Y, T = _ritz_locked(H, 4, True)
    np.testing.assert_allclose(H @ Y - Y @ T, 0, atol=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_small_nonsymmetric_operators_with_restarts_give_true_eigenpairs(seed):
    """Small random operators force restarts that could cut a complex pair's block; what converges must be
    true eigenpairs of the operator."""
    rng = np.random.default_rng(seed + 20)
    n = 40
    A = rng.standard_normal((n, n))
    try:
        r = block_krylov_schur(lambda V: A @ V, n, 5, hermitian=False, block=3, basis_size=12)
    except SolverError:
        return                                   # slow convergence is reported, never a wrong answer
    res = np.linalg.norm(A @ r.vectors - r.vectors * r.values, axis=0) / np.abs(r.values)
    assert res.max() < 1e-8
    ref = np.linalg.eigvals(A)          # each is an eigenvalue (among moduli this close, not always the top 5)
    assert all(np.min(np.abs(ref - v)) < 1e-8 * abs(v) for v in r.values)
