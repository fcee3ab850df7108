"""The shell K^g on a curved shell against Donnell's theory of a circular cylinder with shear-diaphragm ends
(radial and hoop displacements zero at both end rings): the axial buckling load, and the frequencies of a
cylinder stiffened by internal-pressure membrane stresses.

Donnell, for a mode w = sin(k_z z) cos(n theta), k_z = m pi / L, k_t = n / R, k^2 = k_z^2 + k_t^2, under
membrane resultants N_z (axial) and N_t (hoop):

    rho t omega^2 = D k^4 + (E t / R^2) k_z^4 / k^4 + N_z k_z^2 + N_t k_t^2

so the buckling load in axial compression is min over (m, n) of [D k^4 + (E t / R^2) k_z^4 / k^4] / k_z^2 (the
classical E t^2 / (R sqrt(3 (1 - nu^2))) on a long cylinder), and the membrane stresses of an internal pressure
p (N_t = p R, N_z = p R / 2) raise rho t omega^2 of each mode by N_z k_z^2 + N_t k_t^2, whatever the mode's
frequency without them. Donnell's theory holds for n^2 >> 1; the tests use its range."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from freefree.builders.shell_kg import shell_geometric_stiffness
from freefree.builders.tank_wall import cylinder_wall

E, NU, RHO = 7.0e10, 0.3, 2700.0
R = 1.0


def cylinder(n_theta, n_z, length, t):
    """The wall's K, M and K^g of unit resultants, on the DOF that shear diaphragms leave (x and y held at both
    end rings, one axial translation held)."""
    wall = cylinder_wall(R, np.linspace(0.0, length, n_z + 1), n_theta, E=E, nu=NU, t=t, rho=RHO)
    model = wall.model()
    nodes = wall.nodes
    ends = np.flatnonzero((nodes[:, 2] < 1e-9) | (nodes[:, 2] > length - 1e-9))
    keep = np.setdiff1d(np.arange(wall.n_dof), np.concatenate([6 * ends, 6 * ends + 1, [2]]))
    return wall, model.stiffness.tocsr(), model.mass.tocsr(), keep


def donnell(m, n, length, t, n_z=0.0, n_t=0.0):
    """rho t omega^2 of mode (m, n) by Donnell's equation (the module docstring)."""
    kz, kt = m * np.pi / length, n / R
    k2 = kz ** 2 + kt ** 2
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    return D * k2 ** 2 + E * t / R ** 2 * kz ** 4 / k2 ** 2 + n_z * kz ** 2 + n_t * kt ** 2


def test_axial_buckling_load_approaches_donnells_from_above():
    length, t = 1.0, 0.02
    donnell_min = min(donnell(m, n, length, t) / (m * np.pi / length) ** 2 for m in range(1, 40) for n in range(40))
    classical = E * t ** 2 / (R * np.sqrt(3 * (1 - NU ** 2)))
    assert donnell_min == pytest.approx(classical, rel=1e-3)        # this cylinder is long enough
    wall, K, _, keep = cylinder(48, 16, length, t)
    KG = shell_geometric_stiffness(wall, [0.0, -1.0, 0.0]).tocsr()     # N_z = -1 N/m (N_yy: axial)
    A, B = K[keep][:, keep].tocsc(), (-KG)[keep][:, keep].tocsc()
    mu = spla.eigsh(B, k=4, M=A, which="LA", return_eigenvectors=False).max()
    ratio = (1.0 / mu) / donnell_min
    # measured: 1.0575 at 48 x 16 quads, 1.0193 at 64 x 24 (from above, as a displacement model should)
    assert 1.0 < ratio < 1.07


def test_internal_pressure_raises_the_lobar_frequencies_by_its_membrane_stresses():
    length, t, p = 2.0, 0.004, 2.0e5
    n_t, n_z = p * R, p * R / 2
    wall, K, M, keep = cylinder(72, 16, length, t)
    KG = shell_geometric_stiffness(wall, [n_t, n_z, 0.0]).tocsr()     # N_xx hoop, N_yy axial
    th = np.arctan2(wall.nodes[:, 1], wall.nodes[:, 0])
    z = wall.nodes[:, 2]

    def lobar_modes(A):
        """rho t omega^2 of the (1, n) modes, n = 7..10, identified by their radial displacement's
        projection on sin(pi z / L) cos(n theta)."""
        w, V = spla.eigsh(A[keep][:, keep].tocsc(), k=30, M=M[keep][:, keep].tocsc(), sigma=-1.0, which="LM")
        full = np.zeros((wall.n_dof, V.shape[1]))
        full[keep] = V
        radial = np.cos(th)[:, None] * full[0::6] + np.sin(th)[:, None] * full[1::6]
        out = {}
        for n in range(7, 11):
            shape = np.sin(np.pi * z / length)
            fit = np.hypot(shape * np.cos(n * th) @ radial, shape * np.sin(n * th) @ radial)
            fit /= np.linalg.norm(radial, axis=0) * np.linalg.norm(shape * np.cos(n * th))
            j = int(np.argmax(fit))
            assert fit[j] > 0.9, (n, fit[j])
            out[n] = RHO * t * w[j]
        return out

    bare, pressed = lobar_modes(K), lobar_modes(K + KG)
    for n in range(7, 11):
        rise = pressed[n] - bare[n]
        expected = n_z * (np.pi / length) ** 2 + n_t * (n / R) ** 2
        # the rise is 2 to 6 times the bare rho t omega^2 here: the membrane stresses dominate these modes
        assert rise > 2 * bare[n]
        # measured at 72 x 16 quads: 0.969, 0.992, 1.012, 1.031 for n = 7..10 (0.957 .. 1.004 at 96 x 24)
        assert rise / expected == pytest.approx(1.0, abs=0.06), n
        # the bare modes against Donnell: the mesh error grows with n (measured 1.045, 1.079, 1.123, 1.173)
        assert 1.0 < bare[n] / donnell(1, n, length, t) < 1.2, n


def test_the_bending_mode_of_a_long_tensioned_cylinder_rises_as_a_tensioned_beams():
    """n = 1 (beam bending, outside Donnell's range) of a cylinder L = 10 R under an axial membrane tension
    N_z: a simply supported beam with tension P = 2 pi R N_z, mu omega^2 = EI (pi / L)^4 + P (pi / L)^2,
    mu = 2 pi R rho t, I = pi R^3 t; the tension's share P (pi / L)^2 / mu is what K^g adds (t = 40 mm)."""
    length, t, n_z = 10.0, 0.04, 2.0e6
    wall, K, M, keep = cylinder(24, 40, length, t)
    KG = shell_geometric_stiffness(wall, [0.0, n_z, 0.0]).tocsr()
    mu, inertia, tension, k = 2 * np.pi * R * RHO * t, np.pi * R ** 3 * t, 2 * np.pi * R * n_z, np.pi / length

    z = wall.nodes[:, 2]

    def first_bending(A, near):
        """The mode near ``near`` whose cross-sections translate sideways as a whole (sin(pi z / L) in u_x and
        u_y: a bending pair comes in any mix of the two); many ovalling shell modes (n >= 2) lie below it on
        this thin wall."""
        w, V = spla.eigsh(A[keep][:, keep].tocsc(), k=12, M=M[keep][:, keep].tocsc(), sigma=near, which="LM")
        full = np.zeros((wall.n_dof, V.shape[1]))
        full[keep] = V
        shape = np.sin(np.pi * z / length)
        translations = np.sqrt(sum(np.linalg.norm(full[i::6], axis=0) ** 2 for i in range(3)))
        lateral = np.hypot(shape @ full[0::6], shape @ full[1::6])     # the pair's x and y parts together
        fit = lateral / (np.linalg.norm(shape) * translations)        # 1: every section moves as one
        j = int(np.argmax(fit))
        assert fit[j] > 0.5, fit[j]
        return float(w[j])

    beam, string = E * inertia * k ** 4 / mu, tension * k ** 2 / mu
    bare, tensioned = first_bending(K, beam), first_bending(K + KG, beam + string)
    # the bare beam mode within 1 % of Euler-Bernoulli (shear and the shell's ovalling lower it a little)
    # the bare mode is Timoshenko's more than Euler-Bernoulli's at L = 10 R: shear deformation (1 / (1 + 2.6
    # (pi R / L)^2) = 0.80 for a thin tube, kappa = 1/2) and rotary inertia; measured 0.7835 of the EB value
    assert 0.75 < bare / beam < 0.80
    # the rise is the tension's share, whatever the bare mode (measured 1.0005)
    assert (tensioned - bare) / string == pytest.approx(1.0, abs=0.005)
