"""Newton refinement of nonsymmetric eigenpairs with extended-precision residuals (freefree.refinement),
against closed forms and against the exact eigenvalues of the stored pencil (40-digit Newton,
freefree.validation.refined_eigen, started from the unrefined pairs: its answer does not depend on the start)."""
import numpy as np
import pytest
import scipy.sparse as sp

import freefree.refinement as refinement
from freefree.analysis import EigenSettings, FrfSettings, analyse_case, analyse_frf
from freefree.erd import Bordered
from freefree.refinement import error_bounds, refined_modes
from freefree.validation.refined_eigen import refined_eigenpair
from tests.core.test_eigen_general import FOLLOWER, follower_beam

needs_extended = pytest.mark.skipif(not refinement.HAS_EXTENDED, reason="numpy's longdouble is double here")


def bordered(mm, rr=None) -> Bordered:
    """A Bordered pencil matrix with a one-row border (zero coupling) around a sparse m-block."""
    n = mm.shape[0]
    rr = np.array([[1.0]]) if rr is None else rr
    return Bordered(rr, np.zeros((1, n)), np.zeros((n, 1)), sp.csr_matrix(mm))


def similar_to_diagonal(d) -> tuple[Bordered, Bordered]:
    """K = S diag(d) S^-1 with S a product of unit triangular integer matrices (so S^-1 is one too): K's
    entries are integers below 2^53, stored exactly, and its eigenvalues are exactly d; M = I. The first
    DOF is the border."""
    import sympy
    S = sympy.Matrix([[1, 1, 0, 1], [0, 1, 1, 0], [0, 0, 1, 1], [0, 0, 0, 1]]) * \
        sympy.Matrix([[1, 0, 0, 0], [1, 1, 0, 0], [0, 1, 1, 0], [1, 0, 0, 1]])
    A = S * sympy.diag(*d) * S.inv()
    assert all(a.is_integer for a in A)
    Af = np.array(A.tolist(), dtype=float)
    assert np.abs(Af).max() < 2.0 ** 53
    K = Bordered(Af[:1, :1], Af[:1, 1:], Af[1:, :1], sp.csr_matrix(Af[1:, 1:]))
    return K, Bordered(np.eye(1), np.zeros((1, 3)), np.zeros((3, 1)), sp.identity(3, format="csr"))


@needs_extended
def test_a_stiff_pencil_to_its_exact_eigenvalues():
    """Eigenvalues exactly 3, 7, 1e10 and 5e9 (:func:`similar_to_diagonal`): LAPACK's geev leaves the two
    lowest about 1e-6 off, as the bound (1) says it may; refined, both are within the bound with the
    extended precision's eps (4e-9 here) of the exact ones and a thousand times closer than before, the
    modes keep their scale (x^H M x), and their residual drops."""
    K, M = similar_to_diagonal([3, 7, 10 ** 10, 5 * 10 ** 9])
    w, V = np.linalg.eig(K.to_dense())
    order = np.argsort(w.real)[:2]
    lam0, X0 = w[order], V[:, order]
    err0 = np.abs(lam0 - [3, 7]) / [3, 7]
    bounds = error_bounds(K, M, lam0, X0)
    assert np.all(bounds > 1e-6) and np.all(err0 < 10 * bounds) and err0.max() > 1e-7
    lam, X, rec = refined_modes(K, M, lam0, X0, backend="superlu")
    err = np.abs(lam - [3, 7]) / [3, 7]
    assert err.max() < rec.largest_bound_refined < 1e-8 and np.all(err < 1e-3 * err0)
    assert rec.refined == 2 and rec.skipped == {} and max(rec.steps) <= refinement.MAX_STEPS
    np.testing.assert_allclose(np.einsum("ij,ij->j", X.conj(), M.matvec(X)).real,
                               np.einsum("ij,ij->j", X0.conj(), M.matvec(X0)).real, rtol=1e-12)

    def residual(lam, X):
        return np.abs(K.matvec(X) - M.matvec(X) * lam).max() / np.abs(K.matvec(X)).max()

    assert residual(lam, X) < residual(lam0, X0)


@needs_extended
def test_a_start_that_does_not_converge_is_kept():
    """A start between two eigenvalues (5 with a rough mode, between the exact 3 and 7) is not moved to
    either: the iteration does not settle, the pair is kept and the record says so."""
    K, M = similar_to_diagonal([3, 7, 10 ** 10, 5 * 10 ** 9])
    lam0, X0 = np.array([5.0 + 0j]), np.array([[1.0], [0.5], [0.2], [0.1]], dtype=complex)
    lam, X, rec = refined_modes(K, M, lam0, X0, backend="superlu", above=0.0)
    assert rec.skipped == {"not converged": 1} and rec.refined == 0
    np.testing.assert_array_equal(lam, lam0)
    np.testing.assert_array_equal(X, X0)


@needs_extended
def test_a_spent_time_budget_leaves_the_rest_as_they_are():
    """Each mode refined factorizes a matrix of the system's size: with the budget spent before the first,
    every candidate keeps the solver's pair, counted as such."""
    K, M = similar_to_diagonal([3, 7, 10 ** 10, 5 * 10 ** 9])
    w, V = np.linalg.eig(K.to_dense())
    order = np.argsort(w.real)[:2]
    lam, X, rec = refined_modes(K, M, w[order], V[:, order], backend="superlu", budget_seconds=0.0)
    assert rec.refined == 0 and rec.skipped == {"time budget spent": 2}
    np.testing.assert_array_equal(lam, w[order])


@needs_extended
def test_what_is_not_refined_keeps_the_solvers_pair():
    """A rigid-body zero, a double eigenvalue and a complex pair are left as given, each with its reason."""
    c = 2.0
    mm = sp.lil_matrix(np.diag([0.0, 5.0, 5.0, 10.0, 11.0]))
    mm[3, 4], mm[4, 3] = c, -c          # 10.5 +- i sqrt(c^2 - 1/4)
    K, M = bordered(mm.tocsr(), np.array([[1e15]])), bordered(np.eye(5))
    w, V = np.linalg.eig(K.to_dense())
    order = np.lexsort((w.imag, w.real))[:5]
    lam0, X0 = w[order], V[:, order]
    lam, X, rec = refined_modes(K, M, lam0, X0, backend="superlu", above=0.0)
    assert rec.refined == 0
    assert rec.skipped == {"rigid-body mode": 1, "repeated or clustered eigenvalue": 2, "complex eigenvalue": 2}
    np.testing.assert_array_equal(lam, lam0)
    np.testing.assert_array_equal(X, X0)


def test_without_an_extended_type_nothing_changes(monkeypatch):
    """Where numpy's longdouble is double (Windows, Apple silicon) the solver's pairs are returned as they are,
    and the record says why."""
    monkeypatch.setattr(refinement, "HAS_EXTENDED", False)
    mm = np.array([[3.0, 1e13], [0.0, 1e13]])
    K, M = bordered(mm), bordered(np.eye(2))
    lam0, X0 = np.array([3.0 + 1e-6]), np.array([[0.0], [1.0], [0.0]])
    lam, X, rec = refined_modes(K, M, lam0, X0, backend="superlu", above=0.0)
    np.testing.assert_array_equal(lam, lam0)
    np.testing.assert_array_equal(X, X0)
    assert rec.refined == 0 and rec.precision.startswith("none")


@needs_extended
@pytest.mark.slow
def test_the_2002_dof_follower_beam_to_the_exact_eigenvalues():
    """The benchmark's follower beam (1,000 elements, 2,002 DOF, control, 10 modes): double precision leaves
    the first bending eigenvalue 4e-6 off the exact one (the bound (1) is 1e-3 there); refined, every
    elastic eigenvalue is within 1e-8 of the exact ones (measured: 2e-11 or less), the left modes stay
    bi-orthonormal, and the residual in double precision is no worse."""
    em = follower_beam(1000)
    plain = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method="lanczos", refine=False))
    refined = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method="lanczos"))
    p, s = plain.solution, refined.solution
    assert s.solver["method"] == "shift-invert-general"
    rec = s.solver["refinement"]
    assert rec["refined"] == 8 and rec["skipped"] == {"rigid-body mode": 2} and rec["largest_bound"] > 1e-4
    Kd, Md = plain.stiffness.to_dense(), em.M.to_dense()
    pairs = [refined_eigenpair(Kd, Md, p.eigenvalues[i], p.vectors[:, i]) for i in range(2, 10)]
    assert max(q.residual for q in pairs) < 1e-30
    exact = np.array([complex(q.eigenvalue) for q in pairs])
    err_plain = np.abs(p.eigenvalues[2:] - exact) / np.abs(exact)
    err = np.abs(s.eigenvalues[2:] - exact) / np.abs(exact)
    assert err_plain.max() > 1e-7                   # what refinement is for
    assert err.max() < 1e-8
    G = s.left_vectors.T @ em.M.matvec(s.vectors)
    assert np.abs(G - np.eye(G.shape[0])).max() < 1e-10
    assert s.solver["max_relative_residual"] < 2 * p.solver["max_relative_residual"]


@needs_extended
def test_a_modal_frf_on_refined_modes_equals_the_one_on_plain_modes():
    """Refinement moves eigenvalues within double precision's uncertainty only: on a beam where the bound
    (1) exceeds the threshold, the modal FRF of a follower case on the refined modes (and their
    re-bi-orthonormalised left modes) equals the one on the solver's own to 1e-6; with the residual
    flexibility (the static solve less the kept modes' static part, r = (K - sigma M)^-1 F - Phi p /
    (lambda - sigma): a small difference of large terms, which magnifies any change of the modes), both
    stay as close to the direct solve as before (measured: 1.7e-3 and 1.6e-3)."""
    from dataclasses import replace
    em = follower_beam(300)
    settings = FrfSettings(frequencies={"start": 5.0, "stop": 800.0, "count": 60}, excitation=[{"dof": [301, 2]}],
                           outputs=[{"name": "tip", "dof": [301, 2], "quantity": "acceleration"}],
                           damping={"structural": 0.03}, method="modal", residual_vectors=False)
    plain = analyse_case(em, FOLLOWER, EigenSettings(n_modes=12, method="lanczos", refine=False))
    refined = analyse_case(em, FOLLOWER, EigenSettings(n_modes=12, method="lanczos"))
    assert refined["solver"]["refinement"]["refined"] >= 5

    def curve(case, settings):
        out = analyse_frf(em, case, settings)["outputs"][0]
        return np.array(out["real"]) + 1j * np.array(out["imag"])

    a, b = curve(plain, settings), curve(refined, settings)
    assert np.abs(a - b).max() < 1e-6 * np.abs(a).max()
    direct = curve(plain, replace(settings, method="direct"))
    with_rv = replace(settings, residual_vectors=True)
    for case in (plain, refined):
        assert np.abs(curve(case, with_rv) - direct).max() < 5e-3 * np.abs(direct).max()


@needs_extended
def test_a_well_conditioned_follower_case_is_not_refined():
    """The follower hex block: every elastic bound (1) is below the threshold, so nothing is factorized again."""
    from tests.core.test_eigen_general import follower_block
    from freefree.analysis import CaseSpec
    em = follower_block()
    r = analyse_case(em, CaseSpec("follower", ["follower", "follower_correction"], False),
                     EigenSettings(n_modes=12, method="lanczos", left_vectors=False))
    rec = r["solver"]["refinement"]
    assert 0 < rec["largest_bound"] < rec["threshold"]
    assert rec["refined"] == 0 and set(rec["skipped"]) <= {"rigid-body mode"}


@needs_extended
def test_a_chord_factorization_that_fails_keeps_the_pair(monkeypatch):
    """Where the chord matrix cannot be factorized (too large, singular), the mode keeps the solver's pair."""
    from freefree.errors import SolverError

    def refuse(self, lam0):
        raise SolverError("too large")

    monkeypatch.setattr(refinement._Pencil, "chord", refuse)
    K, M = similar_to_diagonal([3, 7, 10 ** 10, 5 * 10 ** 9])
    w, V = np.linalg.eig(K.to_dense())
    order = np.argsort(w.real)[:2]
    lam, X, rec = refined_modes(K, M, w[order], V[:, order], backend="superlu")
    assert rec.refined == 0 and rec.skipped == {"chord factorization failed": 2}
    np.testing.assert_array_equal(lam, w[order])


@needs_extended
def test_the_beam_falls_back_to_superlu_where_pardiso_perturbs_a_pivot():
    """On the 300-element follower beam PARDISO perturbs a pivot of K - lambda_0 M at an eigenvalue, and the
    chord matrices are SuperLU's; the refined eigenvalues keep their order."""
    from freefree.factor import pardiso_available
    if not pardiso_available():
        pytest.skip("PARDISO is not installed")
    em = follower_beam(300)
    s = analyse_case(em, FOLLOWER, EigenSettings(n_modes=12, method="lanczos", backend="pardiso")).solution
    rec = s.solver["refinement"]
    assert rec["refined"] >= 5 and "chord factorization failed" not in rec["skipped"]
    assert np.all(np.diff(s.eigenvalues.real) >= 0)
    assert 0 < rec["largest_bound_refined"] < rec["largest_bound"] * 1e-3
