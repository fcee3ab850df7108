"""Semi-analytical (potential-flow series) solution of a free-free rigid box tank in gravity, lateral plane.

An independent reference for the finite-element liquid of :mod:`freefree.fluids` on the paper's box tank
(docs/method.md sections 7-8): the same physics, solved with the exact harmonic functions of the rectangular tank
instead of a mesh.

Tank of width a along x and b along y, liquid depth h, density rho, gravity g along -z; origin (the ERD point)
at the bottom centre; the rigid walls have mass m_w, c.g. height z_w and inertia I_w about the y axis through
the origin. Coordinates of the x-z plane: the tank's translation u (x), its rotation theta (about y) and the
free surface's elevation relative to the tank,

    eta(xi) = sum_{j=1..N} q_j S_j(xi),   S_j = sin(lambda_j xi),   lambda_j = (2j - 1) pi / a,

the surface shapes that are odd in x (the even ones and those that vary along y carry no lateral force or
moment and stay the clamped-tank modes, omega^2 = g k tanh(k h)). Every S_j has zero mean, so the liquid's
volume is conserved exactly.

Kinetic energy. The velocity potential is Phi = udot x + thetadot Psi + sum_j qdot_j phi_j with

    phi_j = sin(lambda_j x) cosh(lambda_j z) / (lambda_j sinh(lambda_j h))   (d phi_j/dn = S_j on the surface,
                                                                             0 on the walls),
    Psi   = x z + sum_j c_j sin(lambda_j x) sinh(lambda_j (z - h/2)),
            c_j = beta_j / (lambda_j cosh(lambda_j h / 2)),   beta_j = 8 (-1)^j / (a lambda_j^2)

(Stokes-Joukowski potential of the rotation, d Psi/dn = (e_y x r).n on all walls and the surface held flat in
the tank). With T = rho/2 int |grad Phi|^2 dV and Green's identity, the liquid's mass matrix is

    M_uu = m,  M_utheta = m h/2,  M_thetatheta = I_eff = rho b int int |grad Psi|^2 dx dz,
    M_uj = rho b s_j,  s_j = int xi S_j dxi = 2 (-1)^(j+1) / lambda_j^2,
    M_thetaj = rho int_dV phi_j (e_y x r).n dS,   M_jk = delta_jk rho b (a/2) coth(lambda_j h) / lambda_j,

to which the walls add m_w, m_w z_w and I_w.

Potential energy. The gravity potential of the liquid in the tank rotated by theta, to second order
(docs/method.md section 7; volume conserved, so int eta = 0):

    V = rho g / 2 int eta^2 dA - rho g theta int xi eta dA - 1/2 m g (h/2) theta^2

    K_jj = rho g b a / 2,   K_thetaj = -rho g b s_j,   K_thetatheta = -m g h/2 (alpha = -m g h_cg) + C.

The walls' own weight is left out, as in the paper's K_rr = diag(0, 0, 0, -7.848, -7.848, 0). The control
moment stiffness C that makes the rotation's eigenvalue zero is the static condensation of K onto theta,
C = m g h/2 + rho g b (a/2) sum_j (2 s_j / a)^2, which tends to m g h/2 + rho g b a^3 / 12 (Parseval: the surface
stays level, eta = theta xi); the truncated sum is used so that the N-term model has an exact zero. With
C = 0 the model has one zero eigenvalue (translation) and one negative one (the pendulum mode).

Example
-------
The paper's tank (walls of 1 mm aluminium): translation (0), the pendulum mode (unstable) and the first two
sloshing modes that move the c.g. sideways, then the same with control (rotation and translation at 0):

>>> r = box_tank_lateral_series(0.2, 0.2, 0.2)
>>> [round(float(f), 4) for f in r.frequencies_hz[:4]], bool(r.unstable[0])
([3.4916, 0.0, 2.2922, 3.4667], True)
>>> rc = box_tank_lateral_series(0.2, 0.2, 0.2, control=True)
>>> round(rc.control_stiffness, 4), [round(float(f), 4) for f in rc.frequencies_hz[:4]]
(9.156, [0.0, 0.0, 2.3826, 3.4914])
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh


@dataclass(frozen=True)
class LateralSeriesResult:
    """Eigen solution of the x-z plane: ``eigenvalues`` omega^2 [rad^2/s^2] ascending (negative: unstable),
    ``frequencies_hz`` sqrt(|omega^2|) / 2 pi, ``control_stiffness`` C [N m] (0 without control), the mass
    and stiffness matrices in (u, theta, q_1..q_N) and the liquid's Stokes-Joukowski inertia about the
    origin."""
    eigenvalues: np.ndarray
    frequencies_hz: np.ndarray
    control_stiffness: float
    mass: np.ndarray
    stiffness: np.ndarray
    liquid_inertia: float

    @property
    def unstable(self) -> np.ndarray:
        return self.eigenvalues < 0


def _rotation_inertia_per_width(a: float, h: float, lam: np.ndarray) -> float:
    """int int |grad Psi|^2 dx dz of the Stokes-Joukowski potential Psi = x z + psi', by Green's identity.

    |grad(xz)|^2 = x^2 + z^2 integrates to the frozen inertia a h^3/3 + h a^3/12; the cross term and
    |grad psi'|^2 are boundary integrals of psi' against d(xz)/dn and d psi'/dn = -2 x (top and bottom)."""
    j = np.arange(1, lam.size + 1)
    beta = 8.0 * (-1.0) ** j / (a * lam ** 2)                 # -2 x = sum beta_j sin(lambda_j x)
    # c_j sinh(lambda_j h/2) = beta_j tanh(lambda_j h/2) / lambda_j, bounded for any h
    c_sinh = beta * np.tanh(lam * h / 2) / lam
    s = 2.0 * (-1.0) ** (j + 1) / lam ** 2                    # int x sin(lambda_j x) dx over the width
    frozen = a * h ** 3 / 3 + h * a ** 3 / 12
    # side walls: 2 int_0^h z psi'(a/2, z) dz, with sin(lambda_j a/2) = (-1)^(j+1)
    side = 2 * np.sum(beta * (-1.0) ** (j + 1) / lam * (h / lam - 2 * np.tanh(lam * h / 2) / lam ** 2))
    cross = 2 * (2 * np.sum(c_sinh * s) + side)               # top + bottom, sides
    own = 2 * np.sum(c_sinh * (-2.0) * s)                     # top + bottom
    return float(frozen + cross + own)


def _rotation_coupling(a: float, b: float, h: float, lam: np.ndarray) -> np.ndarray:
    """int_dV phi_j (e_y x r).n dS for each surface shape (per unit density): side walls (+-z), the surface
    (-x) and the bottom (+x)."""
    j = np.arange(1, lam.size + 1)
    sign = (-1.0) ** (j + 1)                                  # sin(lambda_j a/2)
    s = 2.0 * sign / lam ** 2
    t = lam * h
    # side walls: 2 b sin(lambda a/2) int_0^h z cosh(lambda z) dz / (lambda sinh(lambda h)), with
    # (cosh t - 1) / sinh t = tanh(t/2) so that it stays finite for many terms
    side = 2 * b * sign / lam ** 2 * (h - np.tanh(t / 2) / lam)
    top = -b / (lam * np.tanh(t)) * s
    bottom = b / lam * s * 2 * np.exp(-t) / (1 - np.exp(-2 * t))
    return side + top + bottom


def box_tank_lateral_series(a: float, b: float, h: float, rho: float = 1000.0, g: float = 9.81,
                            wall_mass: float | None = None, wall_zcg: float | None = None,
                            wall_inertia: float | None = None, control: bool = False,
                            n_terms: int = 400) -> LateralSeriesResult:
    """Free-free eigenvalues of the rigid box tank in the x-z plane (module docstring for the equations).

    ``wall_mass``, ``wall_zcg``, ``wall_inertia`` (about the y axis through the bottom centre): the rigid
    walls; by default those of :func:`freefree.builders.box_tank.wall_rigid_body` (the paper's 1 mm aluminium
    box). ``control``: add the moment stiffness C that zeroes the rotation's eigenvalue.
    """
    if wall_mass is None or wall_zcg is None or wall_inertia is None:
        from ..builders.box_tank import wall_rigid_body
        mw, cgw, Iw = wall_rigid_body()
        wall_mass = mw if wall_mass is None else wall_mass
        wall_zcg = float(cgw[2]) if wall_zcg is None else wall_zcg
        wall_inertia = float(Iw[1, 1] + mw * (cgw[0] ** 2 + cgw[2] ** 2)) if wall_inertia is None else wall_inertia
    lam = (2 * np.arange(1, n_terms + 1) - 1) * np.pi / a
    m = rho * a * b * h
    s = 2.0 * (-1.0) ** np.arange(2, n_terms + 2) / lam ** 2
    I_eff = rho * b * _rotation_inertia_per_width(a, h, lam)

    n = n_terms + 2
    M = np.zeros((n, n))
    M[0, 0] = m + wall_mass
    M[0, 1] = M[1, 0] = m * h / 2 + wall_mass * wall_zcg
    M[1, 1] = I_eff + wall_inertia
    M[0, 2:] = M[2:, 0] = rho * b * s
    M[1, 2:] = M[2:, 1] = rho * _rotation_coupling(a, b, h, lam)
    M[2:, 2:] = np.diag(rho * b * (a / 2) / (lam * np.tanh(lam * h)))

    K = np.zeros((n, n))
    K[2:, 2:] = np.diag(np.full(n_terms, rho * g * b * a / 2))
    K[1, 2:] = K[2:, 1] = -rho * g * b * s
    C = m * g * h / 2 + rho * g * b * (a / 2) * np.sum((2 * s / a) ** 2) if control else 0.0
    K[1, 1] = -m * g * h / 2 + C

    lam_eig = eigh(K, M, eigvals_only=True)
    return LateralSeriesResult(lam_eig, np.sqrt(np.abs(lam_eig)) / (2 * np.pi), float(C), M, K, float(I_eff))


def lateral_family_hz(modes: list[dict], component: str = "5", n: int = 3, tol: float = 1e-8) -> list[float]:
    """Frequencies of the first ``n`` non-rigid modes of an analysis result that move in the x-z plane (an
    effective mass about the ERD point in ``component``, "5" = ry, above ``tol``), for comparison with
    :func:`box_tank_lateral_series`: the pendulum mode (if uncontrolled), then the lateral sloshing modes.
    A square tank's x and y modes are a degenerate pair whose computed vectors may mix both planes; a mode
    within 1e-5 of the one before is taken as that pair's partner and skipped."""
    out: list[float] = []
    for m in modes:
        if m["type"] != "rigid" and m["effective_mass"][component] > tol and len(out) < n:
            if not out or abs(m["frequency_hz"] - out[-1]) > 1e-5 * m["frequency_hz"]:
                out.append(float(m["frequency_hz"]))
    return out


__all__ = ["LateralSeriesResult", "box_tank_lateral_series", "lateral_family_hz"]
