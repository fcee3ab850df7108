"""The high-precision eigenvalue reference (freefree.validation.refined_eigen) against closed forms, and the
follower beam's shift-invert eigenvalues against it: the exact eigenvalues of the stored pencil, which no
double-precision solver reaches better than the rounding of its matrices allows."""
import mpmath
import numpy as np
import pytest

import freefree.eigen as eigen
from freefree.analysis import EigenSettings, analyse_case
from freefree.errors import SolverError
from freefree.validation.refined_eigen import refined_eigenpair
from tests.core.test_eigen_general import FOLLOWER, follower_beam


def test_a_symmetric_pencil_to_forty_digits():
    """(K, M) = ([[2, -1], [-1, 2]], I): eigenvalues 1 and 3, from starts good to two digits."""
    K = np.array([[2.0, -1.0], [-1.0, 2.0]])
    for lam0, x0, exact in ((1.02, [1.0, 0.97], 1), (2.95, [1.0, -1.1], 3)):
        r = refined_eigenpair(K, np.eye(2), lam0, np.array(x0))
        assert abs(r.eigenvalue - exact) < mpmath.mpf(10) ** -30 and r.residual < 1e-30 and r.steps <= 12


def test_a_generalized_pencil_with_an_irrational_eigenvalue():
    """K = [[2, 1], [1, 3]], M = diag(1, 2): det(K - l M) = 2 l^2 - 7 l + 5 = 0, l = (7 +- sqrt(9)) / 4 = 1, 2.5;
    and K = [[1, 1], [0, 2]] (nonsymmetric), M = I: 1 and 2, with K = [[0, 1], [2, 0]]: l = +- sqrt 2."""
    r = refined_eigenpair(np.array([[2.0, 1.0], [1.0, 3.0]]), np.diag([1.0, 2.0]), 2.45, np.array([1.0, 0.52]))
    assert abs(r.eigenvalue - mpmath.mpf("2.5")) < mpmath.mpf(10) ** -30
    r = refined_eigenpair(np.array([[0.0, 1.0], [2.0, 0.0]]), np.eye(2), 1.4, np.array([1.0, 1.4]))
    assert abs(r.eigenvalue ** 2 - 2) < mpmath.mpf(10) ** -30           # in the reference's 40 digits


def test_a_complex_pair():
    """K = [[0, 1], [-1, 0]], M = I: eigenvalues +- i, eigenvector (1, i) for i."""
    r = refined_eigenpair(np.array([[0.0, 1.0], [-1.0, 0.0]]), np.eye(2), 0.02 + 0.97j, np.array([1.0, 0.95j]))
    assert abs(r.eigenvalue - 1j) < mpmath.mpf(10) ** -30


def test_a_multiple_eigenvalue_is_refused():
    """Newton's bordered matrix is singular at a double eigenvalue (diag(1, 3, 3), and the same pencil
    rotated) and at a Jordan block ([[1, 1], [0, 1]]): each is refused, not returned."""
    Q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((3, 3)))
    for K, lam0, x0 in ((np.diag([1.0, 3.0, 3.0]), 2.99, [0.01, 1.0, 0.5]),
                        (Q @ np.diag([1.0, 3.0, 3.0]) @ Q.T, 2.99, Q @ np.array([0.01, 1.0, 0.5])),
                        (np.array([[1.0, 1.0], [0.0, 1.0]]), 1.01, [1.0, 0.01])):
        with pytest.raises(SolverError, match="multiple eigenvalue|not converged"):
            refined_eigenpair(K, np.eye(K.shape[0]), lam0, np.asarray(x0))


def test_follower_beam_eigenvalues_against_the_exact_ones(monkeypatch):
    """202 DOF, double precision alone (no refinement): the shift-invert (sparse LU, Arnoldi) eigenvalues of
    the elastic modes equal the exact eigenvalues of the stored pencil (refined from ggev's pairs, an
    independent start) to 1e-8, closer than ggev's own; at 2,002 DOF double precision guarantees the lowest
    elastic eigenvalue only to about 2e-3 (eps lambda_max / lambda_3), and freefree's is 4e-6 off there
    before its own refinement (tests/core/test_refinement.py). With that refinement both solvers' are
    within 1e-12 of the exact ones here."""
    em = follower_beam(100)
    plain = EigenSettings(n_modes=10, method="lanczos", refine=False)
    sol = analyse_case(em, FOLLOWER, plain).solution
    assert sol.solver["method"] == "shift-invert-general" and sol.solver["refinement"] == {"off": True}
    refined = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method="lanczos")).solution
    monkeypatch.setattr(eigen, "GGEV_MAX", 10 ** 9)
    r = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, refine=False))
    ref, K = r.solution, r.stiffness
    assert ref.solver["method"] == "dense-general"
    ggev_refined = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10)).solution
    Kd, Md = K.to_dense(), em.M.to_dense()
    pairs = [refined_eigenpair(Kd, Md, ref.eigenvalues[i], ref.vectors[:, i]) for i in range(2, 10)]
    assert max(p.residual for p in pairs) < 1e-30
    exact = np.array([complex(p.eigenvalue) for p in pairs])

    def error(s):
        return np.abs(s.eigenvalues[2:] - exact) / np.abs(exact)

    assert error(sol).max() < 1e-8 and error(sol).max() < error(ref).max()
    assert error(refined).max() < 1e-12 and error(ggev_refined).max() < 1e-12
    assert refined.solver["refinement"]["refined"] == 8 == ggev_refined.solver["refinement"]["refined"]
