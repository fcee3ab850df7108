"""SuperLU on a general (nonsymmetric) matrix, the factorization of a follower case on an install without
PARDISO: METIS nested dissection on |A| + |A'| and threshold partial pivoting, against scipy's default
COLAMD factorization of the same matrix (less fill, the same solves) and against scipy's ``eigs``."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from benchmarks.models import end_faces, hex_block
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.builders.pressure import pressure_load_stiffness
from freefree.dofsets import DofTable
from freefree.factor import SuperLUFactor, available_backends

PRESSURE = 2.0e7
FOLLOWER = CaseSpec("follower", ["follower", "follower_correction"], False)


@pytest.fixture(scope="module")
def block():
    """A hex block (4 x 4 x 16 cells, 1,445 grids) compressed by follower pressures on its end faces."""
    s = hex_block(4, 4, 16, pressure=PRESSURE)
    return s, pressure_load_stiffness(s.xyz[::3], end_faces(s), PRESSURE)


def shifted(block, sigma=-2.0e4) -> sp.csc_matrix:
    s, Kc = block
    return (s.K + s.KG + Kc - sigma * s.M).tocsc()


def backward_error(A, x, b) -> float:
    return float(np.abs(A @ x - b).max() / (abs(A).sum(axis=1).max() * np.abs(x).max()))


def test_follower_matrix_factor_fills_less_than_colamd_and_solves_the_same(block):
    A = shifted(block)
    assert abs(A - A.T).max() > 1e-6 * abs(A).max()            # nonsymmetric in value
    nd = SuperLUFactor(A, symmetric=False)
    colamd = SuperLUFactor(A, symmetric=False, ordering="colamd")
    assert nd.ordering == "metis" and colamd.ordering == "colamd"
    assert nd.factor_nnz < 0.7 * colamd.factor_nnz
    assert nd.row_exchanges == 0                                # the diagonal pivots stand
    b = np.random.default_rng(3).standard_normal((A.shape[0], 2))
    for transpose in (False, True):
        x, y = nd.solve(b, transpose=transpose), colamd.solve(b, transpose=transpose)
        assert backward_error(A.T if transpose else A, x, b) < 1e-15
        np.testing.assert_allclose(x, y, rtol=1e-8, atol=1e-10 * np.abs(y).max())


@pytest.mark.parametrize("dtype", [float, complex])
def test_rotations_beside_translations_keep_their_diagonal_pivots(dtype):
    """A shell's rotation columns have a diagonal far below their coupling to the translations in its
    units: unscaled, threshold pivoting exchanged most of their rows and lost the nested-dissection fill
    (a 14,640-DOF cylinder: 20.8 M entries against COLAMD's 9.9 M); scaled to a unit diagonal the pivots
    stand and the factor fills less than COLAMD's. Real: a follower-like matrix (K + K^g + a nonsymmetric
    part of 1e-4 of K, shifted); complex: the dynamic stiffness of the same shell near its resonances."""
    from benchmarks.families import cylinder_shell
    m = cylinder_shell(20, 30).model
    K, M, KG = sp.csc_matrix(m.stiffness), sp.csc_matrix(m.mass), m.geometric_stiffness["dead"]
    rng = np.random.default_rng(0)
    P = sp.csc_matrix(KG, copy=True)
    P.data = rng.standard_normal(P.nnz) * 1e-4 * abs(K).max()
    P = sp.triu(P, 1)
    K = K + KG + P - 1e-4 * P.T
    A = sp.csc_matrix((K + 1.0e3 * M) if dtype is float else (K * (1 + 0.02j) - 200.0 ** 2 * M), dtype=dtype)
    assert abs(A - A.T).max() > 1e-8 * abs(A).max()
    f = SuperLUFactor(A, symmetric=False)
    colamd = SuperLUFactor(A, symmetric=False, ordering="colamd")
    assert f.ordering == "metis" and f.row_exchanges < 0.01 * A.shape[0]
    assert f.factor_nnz < 0.8 * colamd.factor_nnz and colamd.row_exchanges is None
    rhs = rng.standard_normal(A.shape[0]).astype(dtype)
    for transpose in (False, True):
        assert backward_error(A.T if transpose else A, f.solve(rhs, transpose=transpose), rhs) < 1e-15


def test_a_real_factor_solves_a_complex_right_hand_side_in_two_parts(block):
    A = shifted(block)
    f = SuperLUFactor(A, symmetric=False)
    b = np.random.default_rng(6).standard_normal((A.shape[0], 2)) * (1 + 2j)
    x = f.solve(b)
    assert np.iscomplexobj(x) and backward_error(A, x, b) < 1e-15


def test_small_diagonal_pivots_are_exchanged():
    """A matrix whose diagonal is zero in two rows (and small against its column in two more) cannot be
    factorized on the diagonal: the threshold pivoting exchanges those rows and the solve stays accurate."""
    rng = np.random.default_rng(5)
    n = 60
    A = (sp.random(n, n, density=0.08, random_state=rng) + 4.0 * sp.identity(n)).tolil()
    A[0, 0], A[7, 7] = 0.0, 0.0
    A[0, 7], A[7, 0] = 3.0, -2.0
    A[20, 20], A[20, 21], A[21, 20] = 1e-3, 5.0, 5.0
    A = sp.csc_matrix(A)
    f = SuperLUFactor(A, symmetric=False)
    assert f.ordering == "metis"
    b = rng.standard_normal(n)
    x = f.solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(A.toarray(), b), rtol=1e-10, atol=1e-12)
    assert f.row_exchanges >= 2
    for transpose in (False, True):
        At = A.T if transpose else A
        assert backward_error(At, f.solve(b, transpose=transpose), b) < 1e-15


def test_follower_case_reuses_the_symmetric_cases_ordering(block):
    """The follower matrix's pattern (|A| + |A'|) lies within the dead-load case's: its factor takes that
    ordering and solves as with its own."""
    s, Kc = block
    sym = SuperLUFactor((s.K + s.KG + 2.0e4 * s.M + abs(Kc) + abs(Kc).T).tocsc(), symmetric=True)
    A = shifted(block)
    reused = SuperLUFactor(A, symmetric=False, reuse=sym.fill_ordering)
    fresh = SuperLUFactor(A, symmetric=False)
    assert reused.ordering_reused and not fresh.ordering_reused
    b = np.ones(A.shape[0])
    np.testing.assert_allclose(reused.solve(b), fresh.solve(b), rtol=1e-9)


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "dense"])
def test_follower_eigenvalues_on_each_backend_equal_scipy_eigs(block, backend):
    s, Kc = block
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"follower": s.KG}, Kc)
    lx, ly = s.xyz[:, 0].max(), s.xyz[:, 1].max()
    em = prepare(model, ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), s.cset))
    r = analyse_case(em, FOLLOWER, EigenSettings(n_modes=16, method="lanczos", left_vectors=False,
                                                   backend=backend))
    assert r["solver"]["backend"] == backend
    w = spla.eigs((s.K + s.KG + Kc).tocsc(), k=16, M=s.M.tocsc(), sigma=r["solver"]["shift"], which="LM",
                  return_eigenvectors=False)
    w = w[np.lexsort((w.imag, w.real))]
    lam = r.solution.eigenvalues
    np.testing.assert_allclose(lam[6:], w[6:], rtol=1e-8)      # elastic modes (the six rigid ones near 0)


def test_direct_frf_orders_once_for_the_grid_and_equals_dense(block, monkeypatch):
    """The direct frequency response on SuperLU (complex, pivoted) computes A_mm's nested dissection at the
    first frequency and keeps it for the rest (the same pattern), and equals LAPACK's dense solve of each
    frequency, through resonances of the follower case's nonsymmetric dynamic stiffness."""
    import freefree.factor as factor
    from freefree import frf
    s, Kc = block
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"follower": s.KG}, Kc)
    lx, ly = s.xyz[:, 0].max(), s.xyz[:, 1].max()
    em = prepare(model, ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), s.cset))
    K = em.stiffness(["follower", "follower_correction"])[0]
    assert K.asymmetry() > 1e-8
    orderings = []
    nd = factor.nested_dissection
    monkeypatch.setattr(factor, "nested_dissection", lambda A: orderings.append(A.shape) or nd(A))
    f = np.linspace(50.0, 3000.0, 6)
    F = np.zeros(K.shape[0], dtype=complex)
    F[[0, 40, 800]] = 1.0, 0.5j, -2.0
    q = frf.direct_frf(K, em.M, F, f, structural_g=0.02, backend="superlu")
    assert len(orderings) == 1
    Kd, Md = K.to_dense(), em.M.to_dense()
    for j, fj in enumerate(f):
        ref = np.linalg.solve(Kd * (1 + 0.02j) - (2 * np.pi * fj) ** 2 * Md, F)
        np.testing.assert_allclose(q[:, j], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
