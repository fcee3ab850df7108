"""Nonsymmetric (follower) eigen solves: shift-invert (ARPACK's Arnoldi, the default, and block Krylov-Schur) on one LU against LAPACK's dense
general solve (ggev) and the dense shift-inverted matrix (geev), left modes, complex (flutter) pairs and
the modal frequency response on the left modes."""
import numpy as np
import pytest
import scipy.linalg as la

import freefree.eigen as eigen
from benchmarks.models import end_faces, hex_block
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, FrfSettings, Model, analyse_case, analyse_frf, prepare
from freefree.builders.beam2d import planar_beam
from freefree.builders.pressure import pressure_load_stiffness
from freefree.dofsets import DofTable
from freefree.factor import available_backends

FOLLOWER = CaseSpec("follower", ["follower", "follower_correction"], True)


def follower_beam(n_el, compression=2000.0):
    b = planar_beam(n_elements=n_el, length=1.0, mass_per_length=10.0, EI=1000.0, compression=compression)
    model = Model(b.dofs, b.mass, b.stiffness, {"follower": b.geometric_stiffness["follower"]}, b.follower_correction)
    return prepare(model, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (n_el + 1, 2)]))


def follower_block(nx=3, ny=3, nz=10, p=2.0e7):
    """A free-free solid block compressed by follower pressures on its end faces: K + K^g + K^cor."""
    s = hex_block(nx, ny, nz, pressure=p)
    Kc = pressure_load_stiffness(s.xyz[::3], end_faces(s), p)
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"follower": s.KG}, Kc)
    return prepare(model, ErdSettings((0.5, 0.5, 0.0), (1, 2, 3, 4, 5, 6), s.cset))


def relative_residuals(K, M, sol):
    V = sol.vectors
    R = K.matvec(V) - M.matvec(V) * sol.eigenvalues
    return np.linalg.norm(R, axis=0) / np.maximum(np.linalg.norm(K.matvec(V), axis=0), 1e-300)


ALGORITHMS = pytest.mark.parametrize("algorithm", ["auto", "block"])


@ALGORITHMS
@pytest.mark.parametrize("method", ["lanczos", "dense"])
def test_follower_beam_equals_the_dense_general_solve(method, algorithm):
    em = follower_beam(150)                   # 302 DOF: shift-invert (sparse LU, or dense LU with "dense")
    r = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method=method, algorithm=algorithm))
    sol, K = r.solution, r.stiffness
    assert sol.solver["method"] == "shift-invert-general"
    assert sol.solver["backend"] == ("dense" if method == "dense" else available_backends()[0])
    ref = eigen._dense_general(K, em.M, 10)
    np.testing.assert_allclose(sol.eigenvalues[2:], ref.eigenvalues[2:], rtol=1e-7)
    # controlled rigid modes (the shared shifted factor gives phi_mr to round-off on the sparse path)
    assert np.max(np.abs(sol.eigenvalues[:2])) < (2 * np.pi * (1e-5 if method == "lanczos" else 1e-3)) ** 2
    # the dense shift-inverted matrix (geev, balanced): a second reference, to the conditioning of the modes
    sigma = sol.solver["shift"]
    Kd, Md = K.to_dense(), em.M.to_dense()
    theta = la.eigvals(la.solve(Kd - sigma * Md, Md))
    lam = np.sort_complex(sigma + 1 / theta[np.argsort(-np.abs(theta))[:10]])
    np.testing.assert_allclose(sol.eigenvalues[2:], lam[2:], rtol=1e-7)
    # more accurate than ggev itself: the residual K x - lambda M x
    assert np.max(relative_residuals(K, em.M, sol)[2:]) < 1e-6
    assert np.max(relative_residuals(K, em.M, sol)[2:]) < np.max(relative_residuals(K, em.M, ref)[2:])
    # left modes: bi-orthonormal, psi' K phi = Lambda
    Psi, V = sol.left_vectors, sol.vectors
    np.testing.assert_allclose(Psi.T @ em.M.matvec(V), np.eye(10), atol=1e-9)
    D = Psi.T @ K.matvec(V)
    np.testing.assert_allclose(np.diag(D), sol.eigenvalues, rtol=1e-7, atol=1e-3)
    assert np.abs(D - np.diag(np.diag(D))).max() < 1e-7 * np.abs(sol.eigenvalues).max()


@ALGORITHMS
def test_follower_solid_block_equals_the_dense_general_solve(algorithm):
    em = follower_block()
    r = analyse_case(em, FOLLOWER, EigenSettings(n_modes=14, method="lanczos", algorithm=algorithm))
    sol, K = r.solution, r.stiffness
    assert not r["symmetric"] and sol.solver["method"] == "shift-invert-general"
    ref = eigen._dense_general(K, em.M, 14)
    np.testing.assert_allclose(sol.eigenvalues[6:], ref.eigenvalues[6:], rtol=1e-8)
    assert r["max_rigid_frequency_hz"] < 1e-3
    assert [m["type"] for m in r["modes"]].count("rigid") == 6
    G = sol.left_vectors.T @ em.M.matvec(sol.vectors)
    np.testing.assert_allclose(G, np.eye(14), atol=1e-9)
    # the same model without its follower correction: symmetric and different, so K^cor was in the solve
    r_sym = analyse_case(em, CaseSpec("dead", ["follower"], True), EigenSettings(n_modes=14, method="lanczos"))
    assert r_sym["symmetric"]
    assert np.max(np.abs(np.array([m["eigenvalue"] for m in r_sym["modes"]])[6:] - sol.eigenvalues[6:].real)
                  / np.abs(sol.eigenvalues[6:])) > 1e-4


@ALGORITHMS
def test_flutter_pairs_are_complex_and_kept(algorithm):
    """A circulatory (skew) stiffness between two modes, c > |lambda_2 - lambda_1| / 2, makes them a complex
    pair (flutter): 1.5 +- i sqrt(c^2 - 1/4). The pair is found with its conjugate, never dropped."""
    import scipy.sparse as sp
    from freefree.erd import Bordered
    n, c = 400, 2.0
    mm = sp.diags(np.arange(1.0, n + 1.0)).tolil()
    mm[0, 1], mm[1, 0] = c, -c
    K = Bordered(np.array([[50.5]]), np.zeros((1, n)), np.zeros((n, 1)), mm.tocsr())
    M = Bordered(np.eye(1), np.zeros((1, n)), np.zeros((n, 1)), sp.identity(n, format="csr"))
    sol = eigen.lowest_modes(K, M, 6, symmetric=False, method="lanczos", shift=-1.0, algorithm=algorithm)
    assert ("ARPACK" in sol.solver["library"]) == (algorithm == "auto")
    assert sol.solver["method"] == "shift-invert-general"
    pair = 1.5 + 1j * np.sqrt(c**2 - 0.25) * np.array([-1, 1])
    np.testing.assert_allclose(sol.eigenvalues[:2], pair, rtol=1e-10)
    np.testing.assert_allclose(sol.eigenvalues[2:], [3.0, 4.0, 5.0, 6.0], rtol=1e-10)
    G = sol.left_vectors.T @ M.matvec(sol.vectors)
    np.testing.assert_allclose(G, np.eye(6), atol=1e-9)
    np.testing.assert_allclose(sol.left_vectors.T @ K.matvec(sol.vectors), np.diag(sol.eigenvalues), atol=1e-8)


def test_modal_frf_on_the_sparse_left_modes_equals_the_one_on_ggev_modes(monkeypatch):
    """The modal FRF of a follower case superposed on the shift-invert right and left modes equals the one on
    ggev's modes (same truncation, residual flexibility) on a beam small enough for ggev to be accurate, and
    both approach the direct solve."""
    em = follower_beam(30)
    settings = dict(frequencies={"start": 5.0, "stop": 800.0, "count": 80}, excitation=[{"dof": [31, 2]}],
                    outputs=[{"name": "tip", "dof": [31, 2], "quantity": "acceleration"},
                             {"name": "mid", "dof": [16, 2], "quantity": "displacement"}],
                    damping={"structural": 0.03}, method="modal")
    dense = analyse_case(em, FOLLOWER, EigenSettings(n_modes=12, method="dense"))
    assert dense["solver"]["method"] == "dense-general"
    monkeypatch.setattr(eigen, "GGEV_MAX", 10)
    sparse = analyse_case(em, FOLLOWER, EigenSettings(n_modes=12, method="lanczos"))
    assert sparse["solver"]["method"] == "shift-invert-general"
    z = lambda o: np.array(o["real"]) + 1j * np.array(o["imag"])     # noqa: E731
    direct = [z(o) for o in analyse_frf(em, dense, FrfSettings(**{**settings, "method": "direct"}))["outputs"]]
    for rv in (False, True):
        a = [z(o) for o in analyse_frf(em, sparse, FrfSettings(**settings, residual_vectors=rv))["outputs"]]
        b = [z(o) for o in analyse_frf(em, dense, FrfSettings(**settings, residual_vectors=rv))["outputs"]]
        for za, zb, zd in zip(a, b, direct):
            # plain truncation: the modes alone; with the residual flexibility of the cut-off modes, which
            # each path computes with its own shift, a little less close
            assert np.abs(za - zb).max() < (1e-5 if rv else 1e-7) * np.abs(zb).max()
            if rv:                      # truncated modal with the residual flexibility vs direct
                assert np.abs(za - zd).max() < 0.02 * np.abs(zd).max()


def test_a_factor_that_cannot_fit_is_refused_with_its_size(monkeypatch):
    import freefree.factor as factor
    from freefree.errors import SolverError
    em = follower_beam(150)
    monkeypatch.setattr(factor, "available_memory", lambda: 1000)
    with pytest.raises(SolverError, match=r"needs about .* GiB, more than the .* GiB of memory available"):
        analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method="lanczos", backend="superlu"))


def test_follower_beam_controlled_rigid_pair_at_every_size():
    """The controlled follower beam has a double zero eigenvalue; ARPACK's Arnoldi sometimes returns one of
    its eigenvectors twice (on the right or the left pass: 4 of these 13 sizes with MKL 2026.2), which
    would wreck the two-sided Rayleigh-Ritz. Those runs are redone by the block solver: at every size the
    modes satisfy K q = lambda M q, the rigid pair stays at zero, and the flexible eigenvalues equal
    those of the dense shift-inverted matrix (LAPACK geev)."""
    for n_el in range(140, 400, 20):
        em = follower_beam(n_el)
        r = analyse_case(em, FOLLOWER, EigenSettings(n_modes=10, method="lanczos"))
        sol = r.solution
        assert sol.solver["max_relative_residual"] < 1e-6, n_el
        assert np.max(relative_residuals(r.stiffness, em.M, sol)[2:]) < 1e-6, n_el
        assert np.max(np.abs(sol.eigenvalues[:2])) < (2 * np.pi * 1e-5) ** 2, n_el
        if n_el % 60 == 20:           # the dense shift-inverted matrix (geev; ggev loses digits as n grows)
            sigma = sol.solver["shift"]
            Kd, Md = r.stiffness.to_dense(), em.M.to_dense()
            theta = la.eigvals(la.solve(Kd - sigma * Md, Md))
            lam = np.sort_complex(sigma + 1 / theta[np.argsort(-np.abs(theta))[:10]])
            # both lose digits of the first flexible mode as the elements shorten (eps ||K|| / lambda_3)
            np.testing.assert_allclose(sol.eigenvalues[2:], lam[2:], rtol=1e-6)


def test_dependent_arnoldi_vectors_are_solved_again_by_the_block_solver(monkeypatch):
    """A stand-in for ARPACK that returns its first eigenvector twice: the pairs come from block Krylov-Schur
    instead, independent, with the reason recorded, and the modes are those of the plain run."""
    em = follower_beam(160)
    settings = EigenSettings(n_modes=10, method="lanczos", left_vectors=False)
    plain = analyse_case(em, FOLLOWER, settings).solution
    real = eigen.arnoldi_pairs

    def duplicated(*args, **kwargs):
        r = real(*args, **kwargs)
        r.vectors[:, 1] = r.vectors[:, 0]
        return r

    monkeypatch.setattr(eigen, "arnoldi_pairs", duplicated)
    sol = analyse_case(em, FOLLOWER, settings).solution
    assert "block Krylov-Schur" in sol.solver["right"]["note"]
    assert "note" not in plain.solver["right"]
    assert sol.solver["max_relative_residual"] < 1e-6
    assert eigen.vectors_independent(sol.vectors)
    np.testing.assert_allclose(sol.eigenvalues[2:], plain.eigenvalues[2:], rtol=1e-9)


def test_modes_far_from_the_pencil_are_refused():
    """A solve whose modes do not satisfy K q = lambda M q raises instead of returning them."""
    from freefree.errors import SolverError
    assert eigen.checked_residual(1e-8) == 1e-8
    with pytest.raises(SolverError, match="relative residual 1"):
        eigen.checked_residual(1.0)
    with pytest.raises(SolverError):
        eigen.checked_residual(float("nan"))
