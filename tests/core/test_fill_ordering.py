"""A factorization reuses the fill ordering of an earlier one whose pattern covers its own: the same factor
and the same solves as with its own ordering; a pattern with entries outside gets its own ordering."""
import numpy as np
import pytest
import scipy.sparse as sp

from benchmarks.models import hex_block
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.dofsets import DofTable
from freefree.factor import available_backends, factorize

SPARSE = [b for b in available_backends() if b != "dense"]


@pytest.fixture(scope="module")
def block():
    return hex_block(3, 3, 8)


@pytest.mark.parametrize("backend", SPARSE)
def test_kmm_on_the_shifted_ordering_solves_as_its_own(block, backend):
    A = (block.K + 1.0e3 * block.M).tocsr()         # K - sigma M, sigma < 0: positive definite
    B = (block.K + 1.0 * sp.identity(block.K.shape[0])).tocsr()    # a pattern within A's
    shifted = factorize(A, symmetric=True, backend=backend)
    assert shifted.fill_ordering is not None and not shifted.ordering_reused
    reused = factorize(B, symmetric=True, backend=backend, reuse=shifted.fill_ordering)
    fresh = factorize(B, symmetric=True, backend=backend)
    assert reused.ordering_reused and not fresh.ordering_reused
    b = np.random.default_rng(1).standard_normal((B.shape[0], 3))
    x = reused.solve(b)
    np.testing.assert_allclose(x, fresh.solve(b), rtol=1e-9, atol=1e-12 * np.abs(x).max())
    assert np.abs(B @ x - b).max() < 1e-12 * abs(B).max() * np.abs(x).max()     # backward error
    assert reused.n_negative == fresh.n_negative == 0
    if backend == "pardiso":                       # the pattern lies within A's: no more fill than A's factor
        assert reused.factor_nnz <= shifted.factor_nnz


@pytest.mark.parametrize("backend", SPARSE)
def test_a_pattern_outside_the_ordering_gets_its_own(block, backend):
    A = (block.K + 1.0e3 * block.M).tocsr()
    n = A.shape[0]
    far = sp.csr_matrix(([1.0, 1.0], ([0, n - 1], [n - 1, 0])), shape=(n, n))   # couples the two ends
    C = (A + far).tocsr()
    shifted = factorize(A, symmetric=True, backend=backend)
    other = factorize(C, symmetric=True, backend=backend, reuse=shifted.fill_ordering)
    assert not other.ordering_reused and other.fill_ordering is not shifted.fill_ordering
    b = np.ones(n)
    x = other.solve(b)
    assert np.abs(C @ x - b).max() < 1e-12 * abs(C).max() * np.abs(x).max()


def test_the_cases_of_one_model_share_the_ordering_and_give_the_same_modes(block):
    """An uncontrolled dead-load case factorizes K_mm - sigma M_mm, then K_mm for phi_mr; a second case
    factorizes again: every factorization after the first takes the first one's ordering, and the modes equal
    those of a fresh model solved alone."""
    s = block
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"dead": s.KG})
    erd = ErdSettings((0.5, 0.5, 0.0), (1, 2, 3, 4, 5, 6), s.cset)
    settings = EigenSettings(n_modes=12, method="lanczos")
    em = prepare(model, erd)
    first = analyse_case(em, CaseSpec("dead", ["dead"], False), settings)
    assert em.fill_ordering is not None
    second = analyse_case(em, CaseSpec("dead, control", ["dead"], True), settings)
    assert second["solver"]["fill_ordering_reused"]
    alone = analyse_case(prepare(model, erd), CaseSpec("dead, control", ["dead"], True), settings)
    assert not alone["solver"]["fill_ordering_reused"]
    lam = np.array([m["eigenvalue"] for m in second["modes"]])
    ref = np.array([m["eigenvalue"] for m in alone["modes"]])
    np.testing.assert_allclose(lam[6:], ref[6:], rtol=1e-10)
    assert first["modes"][0]["eigenvalue"] < 0 < lam[6]
