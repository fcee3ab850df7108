"""PARDISO's LDL' with 1 x 1 pivots and its split solves, and the fixed-interface modes of a Craig-Bampton
reduction in the symmetric standard form they give, against the generalized shift-invert mode and LAPACK."""
import numpy as np
import pytest
import scipy.sparse as sp

import freefree.cb as cbmod
from benchmarks.models import hex_block
from freefree.cb import craig_bampton
from freefree.errors import InputError
from freefree.factor import available_backends, factorize, pardiso_available

from .test_cb import BOUNDARY, stick

PARDISO = pytest.mark.skipif(not pardiso_available(), reason="PARDISO (pypardiso + MKL) is not installed")


@pytest.fixture(scope="module")
def block():
    return hex_block(3, 3, 8)


@PARDISO
def test_forward_and_backward_halves_compose_to_the_solve(block):
    A = (block.K + 1.0e3 * block.M).tocsr()               # positive definite
    F = factorize(A, symmetric=True, backend="pardiso", diagonal_pivots=True)
    assert F.split_solves and F.n_negative == 0
    rng = np.random.default_rng(3)
    for b in (rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 2))):
        x = F.backward(F.forward(b))
        np.testing.assert_allclose(x, F.solve(b), rtol=1e-10, atol=1e-14 * np.abs(x).max())
        assert np.abs(A @ x - b).max() < 1e-12 * abs(A).max() * np.abs(x).max()     # backward error
    # D^-1/2 L^-1 P' M P L^-T D^-1/2 is symmetric: u' C w = w' C u
    u, w = rng.standard_normal((2, A.shape[0]))
    C = lambda v: F.forward(block.M @ F.backward(v))     # noqa: E731
    assert abs(u @ C(w) - w @ C(u)) <= 1e-12 * abs(u @ C(w))


@PARDISO
def test_no_split_solves_for_an_indefinite_matrix_nor_by_default(block):
    A = (block.K + 1.0e3 * block.M).tocsr()
    assert not factorize(A, symmetric=True, backend="pardiso").split_solves
    indefinite = factorize(sp.csr_matrix(np.array([[2.0, 1, 0], [1, -3, 1], [0, 1, 2]])), symmetric=True,
                           backend="pardiso", diagonal_pivots=True)
    assert indefinite.n_negative == 1 and not indefinite.split_solves


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "dense"])
def test_an_unrestrained_boundary_is_still_named(backend):
    b = stick()
    with pytest.raises(InputError, match="rigid-body motion"):
        craig_bampton(b.stiffness, b.mass, b.dofs, [(1, 1), (1, 2), (1, 3)], n_modes=3, backend=backend)


@PARDISO
def test_standard_form_modes_equal_the_generalized_mode_and_lapack(monkeypatch):
    """The same reduction three ways: the sparse path on the split solves (standard form), the sparse path on
    an LDL' without them (generalized shift-invert), and dense LAPACK eigh(M_ii, K_ii). This stick's K_ii
    has a condition number near 1e12: the three agree to about 1e-8 in its lowest modes."""
    b = stick(n_el=100)
    run = lambda: craig_bampton(b.stiffness, b.mass, b.dofs, BOUNDARY, cutoff_hz=1000.0, backend="pardiso")  # noqa: E731
    dense = run()
    monkeypatch.setattr(cbmod, "DENSE_INTERIOR_MAX", 0)
    used = []
    real = cbmod._sparse_fixed_interface_modes
    monkeypatch.setattr(cbmod, "_sparse_fixed_interface_modes",
                        lambda K, M, f, k: used.append(f.split_solves) or real(K, M, f, k))
    standard = run()
    real_factorize = cbmod.factorize
    monkeypatch.setattr(cbmod, "factorize", lambda A, **kw: real_factorize(A, **{**kw, "diagonal_pivots": False}))
    generalized = run()
    assert used and used[0] is True and used[-1] is False
    assert dense.n_modes == standard.n_modes == generalized.n_modes > 5
    np.testing.assert_allclose(standard.eigenvalues, dense.eigenvalues, rtol=1e-8)
    np.testing.assert_allclose(generalized.eigenvalues, dense.eigenvalues, rtol=1e-8)
    q, bset = slice(len(BOUNDARY), None), slice(0, len(BOUNDARY))
    for m in (standard, generalized):    # the reduced matrices (a mode's sign is free: M_bq up to column signs)
        np.testing.assert_allclose(m.K, dense.K, rtol=1e-8, atol=1e-8 * np.abs(dense.K).max())
        np.testing.assert_allclose(m.M[bset, bset], dense.M[bset, bset], rtol=1e-7)
        np.testing.assert_allclose(np.diag(m.M)[:3], 350.0, rtol=1e-7)      # the total mass, on the ring
        np.testing.assert_allclose(np.abs(m.M[bset, q]), np.abs(dense.M[bset, q]), rtol=1e-6,
                                   atol=1e-8 * np.abs(dense.M).max())
    # the modal block: M_qq = I, K_qq = diag(lambda)
    np.testing.assert_allclose(standard.M[q, q], np.eye(standard.n_modes), atol=1e-10)
    np.testing.assert_allclose(np.diag(standard.K[q, q]), standard.eigenvalues, rtol=1e-10)
