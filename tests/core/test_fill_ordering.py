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


@pytest.mark.skipif("pardiso" not in SPARSE, reason="PARDISO is not installed")
def test_kmm_as_the_shifted_handles_second_factor_solves_as_its_own(block):
    """K_mm of the same pattern as K_mm - sigma M_mm becomes the second numeric factor of the shifted one's
    PARDISO handle, on its symbolic analysis: the same solves and inertia as a factor of its own, usable
    after the first is dropped, and the slot free again once it is gone."""
    import gc
    A = (block.K + 1.0e3 * block.M).tocsr()
    B = (block.K + 5.0 * block.M).tocsr()       # another shift: the same pattern (PARDISO reads the upper half)
    assert sp.triu(abs(A) + abs(B)).nnz == sp.triu(A).nnz == sp.triu(B).nnz
    shifted = factorize(A, symmetric=True, backend="pardiso")
    own = factorize(B, symmetric=True, backend="pardiso")
    second = factorize(B, symmetric=True, backend="pardiso", share=shifted)
    assert second.symbolic_shared and not own.symbolic_shared
    b = np.random.default_rng(2).standard_normal((B.shape[0], 4))
    x = second.solve(b)
    np.testing.assert_allclose(x, own.solve(b), rtol=1e-9, atol=1e-12 * np.abs(x).max())
    np.testing.assert_allclose(shifted.solve(b), factorize(A, symmetric=True, backend="pardiso").solve(b),
                               rtol=1e-9, atol=1e-12 * np.abs(x).max())       # the first factor is intact
    assert second.n_negative == own.n_negative == 0
    third = factorize(B, symmetric=True, backend="pardiso", share=shifted)
    assert not third.symbolic_shared                       # the handle's second slot is taken
    del shifted, third
    gc.collect()
    np.testing.assert_allclose(second.solve(b), x, rtol=1e-12)          # keeps its handle alive
    owner = second._owner
    del second
    gc.collect()
    assert factorize(B, symmetric=True, backend="pardiso", share=owner).symbolic_shared     # the slot is free


@pytest.mark.skipif("pardiso" not in SPARSE, reason="PARDISO is not installed")
def test_a_pattern_within_shares_on_explicit_zeros_and_one_outside_does_not(block):
    """K_mm whose pattern lies within the shifted matrix's (the mass couples DOF the stiffness does not) is
    placed on that pattern with explicit zeros and shares its symbolic analysis; a matrix with an entry
    outside it gets a handle of its own. Both solve their own matrix."""
    A = (block.K + 1.0e3 * block.M).tocsr()
    n = A.shape[0]
    i, j = sp.triu(A, k=1).nonzero()
    within = A.tolil()
    within[i[0], j[0]] = within[j[0], i[0]] = 0.0          # one coupling fewer
    within = within.tocsr()
    within.eliminate_zeros()
    outside = (A + sp.csr_matrix(([1.0, 1.0], ([0, n - 1], [n - 1, 0])), shape=(n, n))).tocsr()
    b = np.ones(n)
    for B, shares in ((within, True), (outside, False)):
        shifted = factorize(A, symmetric=True, backend="pardiso")
        other = factorize(B, symmetric=True, backend="pardiso", share=shifted)
        assert other.symbolic_shared is shares
        x = other.solve(b)
        assert np.abs(B @ x - b).max() < 1e-12 * abs(B).max() * np.abs(x).max()
