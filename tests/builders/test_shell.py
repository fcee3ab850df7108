"""Flat shell quads (membrane + MITC4 bending) against closed forms, and the closed box of plates."""
import numpy as np
import pytest
import scipy.linalg as la

from freefree.builders.shell import box_shell, element_matrices, plate_mesh, shell_mesh
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError
from freefree.modelcheck import free_free_frequencies

E, NU, RHO = 7.0e10, 0.3, 2700.0


def plate(a, b, nx, ny, t, nu=NU):
    nodes, quads = plate_mesh(a, b, nx, ny)
    return shell_mesh(nodes, quads, E=E, nu=nu, t=t, rho=RHO), nodes


def constrained(model, fixed_rows):
    keep = np.setdiff1d(np.arange(model.dofs.size), fixed_rows)
    return model.stiffness[keep][:, keep].toarray(), model.mass[keep][:, keep].toarray(), keep


def test_a_free_element_and_a_free_box_have_exactly_six_rigid_modes():
    P = np.array([[0, 0, 0], [1.2, 0.1, 0.2], [1.0, 0.9, 0.4], [-0.1, 1.0, 0.2]], float)
    P[:, 2] = 0.3 * P[:, 0] - 0.2 * P[:, 1]                     # a tilted, skewed flat quad
    K, M = element_matrices(P, E, NU, 0.002, RHO)
    e = np.sort(np.abs(la.eigvalsh(K))) / np.abs(K).max()
    assert np.all(e[:6] < 1e-13) and e[6] > 1e-9          # six rigid motions, nothing else (drilling included)
    X = rigid_body_vectors(__import__("freefree.dofsets", fromlist=["DofTable"]).DofTable(
        np.repeat(np.arange(4), 6), np.tile(np.arange(1, 7), 4), np.repeat(P, 6, axis=0)), P[0]).toarray()
    assert np.abs(K @ X).max() < 1e-12 * np.abs(K).max()
    box = box_shell(0.2, 0.3, 0.25, np.linspace(-0.1, 0.1, 5), np.linspace(-0.15, 0.15, 6),
                    np.linspace(0, 0.25, 6), E=E, nu=NU, t=0.001, rho=RHO)
    X = rigid_body_vectors(box.dofs, (0.0, 0.0, 0.0)).toarray()
    KX = box.stiffness @ X
    assert np.abs(KX).max() < 1e-8 * abs(box.stiffness).max()
    lam = free_free_frequencies(box.stiffness.toarray(), box.mass.toarray(), 8)
    f = np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * np.pi)
    assert np.all(np.abs(f[:6]) < 1e-3) and f[6] > 50.0, f      # round-off floor of the dense pencil
    # mass of the six walls
    area = 2 * (0.2 * 0.3) + 2 * (0.2 * 0.25) + 2 * (0.3 * 0.25)
    np.testing.assert_allclose((X.T @ box.mass @ X)[0, 0], RHO * 0.001 * area, rtol=1e-12)


def test_simply_supported_plate_frequencies_converge_to_the_closed_form():
    """omega_mn = pi^2 ((m/a)^2 + (n/b)^2) sqrt(D / (rho t)), D = E t^3 / (12 (1 - nu^2))."""
    a, b, t = 1.0, 0.8, 0.01
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    exact = sorted(np.pi ** 2 * ((m / a) ** 2 + (n / b) ** 2) * np.sqrt(D / (RHO * t)) / (2 * np.pi)
                   for m in range(1, 4) for n in range(1, 4))[:3]
    errors = []
    for nel in (8, 16, 24):
        model, nodes = plate(a, b, nel, nel, t)
        edge = np.flatnonzero((nodes[:, 0] < 1e-12) | (nodes[:, 0] > a - 1e-12) | (nodes[:, 1] < 1e-12) |
                              (nodes[:, 1] > b - 1e-12))
        fixed = np.concatenate([edge * 6 + 2, np.arange(nodes.shape[0]) * 6, np.arange(nodes.shape[0]) * 6 + 1,
                                np.arange(nodes.shape[0]) * 6 + 5])       # w on the edges; in-plane and drill off
        K, M, _ = constrained(model, np.unique(fixed))
        f = np.sqrt(la.eigh(K, M, eigvals_only=True, subset_by_index=[0, 2])) / (2 * np.pi)
        errors.append(np.abs(f / exact - 1))
    assert errors[1][0] < 0.005 and errors[2].max() < 0.006            # 16 x 16: 0.3 % on mode 1
    assert np.all(errors[0] > errors[1]) and np.all(errors[1] > errors[2])


def test_thin_cantilever_plate_does_not_lock_and_membrane_stretch_is_exact():
    """A 1 m x 0.1 m strip, t = 1 mm (L/t = 1000), clamped at x = 0, nu = 0: tip load P gives the beam's
    P L^3 / (3 E I) (MITC4: no shear locking); an end tension gives sigma L / E exactly."""
    L, b, t = 1.0, 0.1, 0.001
    model, nodes = plate(L, b, 20, 2, t, nu=0.0)
    clamp = np.flatnonzero(nodes[:, 0] < 1e-12)
    fixed = (clamp[:, None] * 6 + np.arange(6)).ravel()
    K, _, keep = constrained(model, fixed)
    tip = np.flatnonzero(nodes[:, 0] > L - 1e-12)
    pos = {r: i for i, r in enumerate(keep)}
    F = np.zeros(keep.size)
    P = 1.0
    share = np.array([0.25, 0.5, 0.25])                       # consistent end load on 3 tip nodes
    for k, s_ in zip(sorted(tip, key=lambda i: nodes[i, 1]), share):
        F[pos[k * 6 + 2]] = P * s_
    u = np.linalg.solve(K, F)
    w_tip = np.mean([u[pos[k * 6 + 2]] for k in tip])
    I = b * t ** 3 / 12
    assert w_tip == pytest.approx(P * L ** 3 / (3 * E * I), rel=0.01)
    F[:] = 0.0
    for k, s_ in zip(sorted(tip, key=lambda i: nodes[i, 1]), share):
        F[pos[k * 6]] = 1000.0 * s_
    u = np.linalg.solve(K, F)
    np.testing.assert_allclose([u[pos[k * 6]] for k in tip], 1000.0 / (b * t) * L / E, rtol=1e-9)


def test_bad_shells_are_named():
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0]], float)
    with pytest.raises(InputError, match="not in one plane"):
        element_matrices(P, E, NU, 0.001, RHO)
    with pytest.raises(InputError, match="t must be positive"):
        shell_mesh(P[:, :2].tolist() and np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), E=E, nu=NU, t=0.0, rho=RHO)
    with pytest.raises(InputError, match="lines must increase"):
        box_shell(0.2, 0.2, 0.2, np.array([-0.1, 0.2]), np.array([-0.1, 0.1]), np.array([0, 0.2]), E=E, nu=NU,
                  t=0.001, rho=RHO)
