"""Semi-analytical (Lagrange / Rayleigh-Ritz sine series) solution of the planar free-free beam benchmarks.

docs/method.md section 8. Beam of length l, mass per length mu, bending stiffness beta = EI, uniform dead axial force N
(signed: N < 0 in compression; the benchmarks use N = -2000 N), ERD point at s = 0. With k_n = n pi / l,

    u(s) = sum_{n=1..K} A_n sin(k_n s)          (relative to the RRF)
    w(s) = Y + s theta + u(s)                   (absolute lateral displacement)

    T = mu/2 int_0^l (Ydot + s thetadot + udot)^2 ds
    U = beta/2 int_0^l u''^2 ds + 1/2 N l theta^2 + 1/2 N int_0^l u'^2 ds + 1/2 C theta^2

(the axial term is 1/2 N int w'^2 ds: its cross term N theta (u(l) - u(0)) vanishes for a sine series).
Lagrange's equations in q = (Y, theta, A_1..A_K) give M qddot + K q = 0 with the closed-form entries

    M_YY = mu l      M_Ytheta = mu l^2 / 2      M_thetatheta = mu l^3 / 3
    M_Yn = mu (1 - (-1)^n) / k_n                M_thetan = -mu l (-1)^n / k_n
    M_nm = mu l / 2 delta_nm
    K_thetatheta = N l + C                      K_nm = l/2 (beta k_n^4 + N k_n^2) delta_nm
    K_Y. = 0, K_thetan = 0

Benchmark 1 (cset="ends": translation at both ends, global sensing) uses these coordinates; its control spring
acts on theta. Benchmark 2 (cset="clamped": translation and rotation at s = 0, local sensing) substitutes
theta = Psi - u'(0), u'(0) = sum_n k_n A_n, i.e. q = T q' with q' = (Y, Psi, A) and T = I except
T[theta, A_n] = -k_n, and puts the spring 1/2 C Psi^2 on Psi:

    M' = T' M T,    K' = T' K T + C e_Psi e_Psi'
    M'_Yn = M_Yn - k_n M_Ytheta,   M'_Psin = M_thetan - k_n M_thetatheta,
    M'_nm = M_nm - k_n M_thetam - k_m M_thetan + k_n k_m M_thetatheta,
    K'_PsiPsi = N l + C,   K'_Psin = -N l k_n,   K'_nm = K_nm + N l k_n k_m.

Because Psi = g'q with g = (0, 1, k_1..k_K) and g'T = e_Psi', K' = T'(K + C g g')T: (K', M') and
(K + C g g', M) are congruent and have the same eigenvalues. The eigen solve uses the latter, since M' is
badly conditioned (cond about 1e14 at K = 120: the functions sin(k_n s) - k_n s all turn parallel to s)
while M has cond about 3e3.

The control stiffness C is the value that makes the rotational rigid-body eigenvalue zero (section 5), found by
root finding on that eigenvalue. It equals the Schur complement C* = -(K_PsiPsi - K_PsiA K_AA^-1 K_APsi) of the
uncontrolled matrices (force method of section 5 in series coordinates): C* = -N l for benchmark 1 and, by
Sherman-Morrison, C* = -N l / (1 + N l sum_n 2 / (l (beta k_n^2 + N))) for benchmark 2. The benchmark-2 value
converges like 1/K (8824.9 N m at K = 120, 8957.8 N m for K -> infinity at the section-8 data); the frequencies
converge much faster (first 8 modes within 0.005 Hz between K = 120 and 240, hence the n_terms default).

Example
-------
>>> r = beam_series(axial_force=-2000.0, control=True)
>>> round(r.control_stiffness, 6)
2000.0
>>> [round(float(f), 2) for f in r.frequencies_hz]
[0.0, 0.0, 31.88, 95.72, 189.95, 315.94, 473.02, 661.66]
>>> bool(beam_series(axial_force=-2000.0).unstable[0])
True
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import brentq

from ..errors import InputError

CSETS = ("ends", "clamped")


@dataclass
class SeriesResult:
    eigenvalues: np.ndarray      # rad^2/s^2, ascending, first n_modes
    frequencies_hz: np.ndarray   # sqrt(|lambda|)/(2 pi)
    unstable: np.ndarray         # bool: lambda < -tol, tol = 1e-9 max(1, max |lambda|)
    control_stiffness: float     # C used (0.0 when control=False)
    n_terms: int


def _ends_matrices(length, mu, EI, axial_force, n_terms):
    """M, K (no control) in benchmark-1 coordinates q = (Y, theta, A_1..A_K); entries as in the module docstring."""
    l, N = float(length), float(axial_force)
    n = np.arange(1, n_terms + 1)
    k = n * np.pi / l
    sign = (-1.0) ** n
    M = np.zeros((n_terms + 2, n_terms + 2))
    M[0, 0], M[0, 1], M[1, 1] = mu * l, mu * l**2 / 2, mu * l**3 / 3
    M[0, 2:] = mu * (1 - sign) / k
    M[1, 2:] = -mu * l * sign / k
    M[2:, 2:] = np.diag(np.full(n_terms, mu * l / 2))
    M = np.triu(M) + np.triu(M, 1).T
    K = np.zeros_like(M)
    K[1, 1] = N * l
    K[2:, 2:] = np.diag(l / 2 * (EI * k**4 + N * k**2))
    return M, K


def _control_direction(length, cset, n_terms):
    """g with (controlled rotation) = g'q in benchmark-1 coordinates: theta (ends) or Psi = theta + u'(0) (clamped)."""
    g = np.zeros(n_terms + 2)
    g[1] = 1.0
    if cset == "clamped":
        g[2:] = np.arange(1, n_terms + 1) * np.pi / length
    return g


def _clamped_matrices(length, mu, EI, axial_force, control_stiffness, n_terms):
    """M', K' of benchmark 2 in q' = (Y, Psi, A) by the substitution theta = Psi - u'(0) (for checks; badly conditioned)."""
    M, K = _ends_matrices(length, mu, EI, axial_force, n_terms)
    T = np.eye(n_terms + 2)
    T[1, 2:] = -np.arange(1, n_terms + 1) * np.pi / length
    Kp = T.T @ K @ T
    Kp[1, 1] += control_stiffness
    return T.T @ M @ T, Kp


def _solve_matrices(length, mu, EI, axial_force, cset, control_stiffness, n_terms):
    if cset not in CSETS:
        raise InputError(f"cset: expected one of {CSETS}; got {cset!r}")
    if int(n_terms) < 1:
        raise InputError(f"n_terms: expected a positive number of sine terms; got {n_terms}")
    M, K = _ends_matrices(length, mu, EI, axial_force, int(n_terms))
    g = _control_direction(length, cset, int(n_terms))
    return M, K + control_stiffness * np.outer(g, g)


def _lowest_eigenvalues(K, M, count):
    """Lowest `count` eigenvalues of K x = lambda M x, each refined by the Rayleigh quotient x'Kx / x'Mx of its
    eigenvector (eigh alone carries an absolute error of about eps * lambda_max, ~1e-3 at K = 120)."""
    _, X = eigh(K, M, subset_by_index=[0, count - 1])
    return np.sort(np.sum(X * (K @ X), axis=0) / np.sum(X * (M @ X), axis=0))


def _rotational_eigenvalue(M, K):
    """The eigenvalue that crosses zero with C. K's Y row and column are zero, so Y is always a zero mode; for
    lambda != 0 the Y equation gives Y = -M_Yr q_r / M_YY, which removes it exactly (mass condensation)."""
    Mr = M[1:, 1:] - np.outer(M[1:, 0], M[0, 1:]) / M[0, 0]
    return _lowest_eigenvalues(K[1:, 1:], Mr, 1)[0]


def control_stiffness_series(*, length, mu, EI, axial_force, cset, n_terms) -> float:
    """Control moment stiffness C (N m/rad) that makes the rotational rigid-body eigenvalue zero.

    Root finding (brentq) on lambda_rot(C), the lowest eigenvalue of (K + C g g', M) with the Y mode condensed
    out (g = e_theta for cset="ends", g = (0, 1, k_1..k_K) i.e. the spring on Psi = theta + u'(0) for
    "clamped"). lambda_rot increases with C and is zero at C* = -(K_tt - K_tA K_AA^-1 K_At).

    >>> control_stiffness_series(length=1.0, mu=10.0, EI=1000.0, axial_force=-2000.0, cset="ends", n_terms=20)
    2000.0
    """
    M, K = _solve_matrices(length, mu, EI, axial_force, cset, 0.0, n_terms)
    g = _control_direction(length, cset, int(n_terms))

    def lam(C):
        return _rotational_eigenvalue(M, K + C * np.outer(g, g))

    span = abs(axial_force) * length + EI / length       # stiffness scale of the problem, N m
    lo, hi = -span, span
    while lam(lo) > 0:
        lo *= 2
    while lam(hi) < 0:
        hi *= 2
    return float(brentq(lam, lo, hi, xtol=1e-13 * span, rtol=4 * np.finfo(float).eps))


def beam_series(*, length=1.0, mu=10.0, EI=1000.0, axial_force=0.0, cset="ends", control=False,
                n_terms=120, n_modes=8) -> SeriesResult:
    """Eigenvalues of the sine-series beam model of docs/method.md section 8 (see the module docstring).

    axial_force N is signed (negative = compression); cset "ends" is benchmark 1 (spring on theta), "clamped"
    benchmark 2 (spring on Psi = theta + u'(0)). With control=True the spring C comes from
    control_stiffness_series. Solves K x = lambda M x with scipy.linalg.eigh; returns the lowest n_modes
    eigenvalues (rad^2/s^2, ascending), sqrt(|lambda|)/(2 pi) in Hz and unstable = lambda < -tol.

    >>> [round(float(f), 2) for f in beam_series(n_modes=4).frequencies_hz]
    [0.0, 0.0, 35.61, 98.16]
    """
    if not 1 <= int(n_modes) <= int(n_terms) + 2:
        raise InputError(f"n_modes: expected 1..n_terms+2 = {int(n_terms) + 2}; got {n_modes}")
    C = (control_stiffness_series(length=length, mu=mu, EI=EI, axial_force=axial_force, cset=cset,
                                  n_terms=n_terms) if control else 0.0)
    M, K = _solve_matrices(length, mu, EI, axial_force, cset, C, n_terms)
    lam = _lowest_eigenvalues(K, M, int(n_modes))
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    return SeriesResult(eigenvalues=lam, frequencies_hz=np.sqrt(np.abs(lam)) / (2 * np.pi),
                        unstable=lam < -tol, control_stiffness=float(C), n_terms=int(n_terms))
