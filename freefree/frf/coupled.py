"""The modal equations of :mod:`freefree.frf.modal` solved for the modal coordinates eta, uncoupled or coupled
by a viscous damping whose projection Phi' C Phi is not diagonal:

    (diag(lam_c) - w^2 I + i w (diag(c) + C_off)) eta = p,    lam_c = lambda (1 + i g)           (3)

Without C_off each row is equation (2) of :mod:`~freefree.frf.modal`. With it, one dense complex nb x nb
system per frequency (:func:`per_frequency`).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .grid import TWO_PI

_COUPLED_ENTRIES = 1 << 22        # per-frequency solve: matrix entries per batch of frequencies (64 MiB)


def singular_error(w: np.ndarray) -> InputError:
    """The error of a modal system that is singular at a frequency of the grid."""
    return InputError("frf.frequencies: the coupled modal equations are singular at a frequency of the grid "
                      f"({w.min() / TWO_PI:g}..{w.max() / TWO_PI:g} Hz), e.g. 0 Hz with rigid modes")


def uncoupled_coordinates(lam_c: np.ndarray, c: np.ndarray, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """eta_i = p_i / (lam_c_i - w^2 + i c_i w) (n x n_freq), equation (2), as p (Dr - i Di) / (Dr^2 + Di^2) in
    real arithmetic. Where the denominator is exactly zero (lambda = 0 at 0 Hz) the response is undefined:
    zero."""
    Dr = lam_c.real[:, None] - (w * w)[None, :]
    Di = c[:, None] * w[None, :]
    if np.iscomplexobj(lam_c) and np.any(lam_c.imag):         # structural damping
        Di += lam_c.imag[:, None]
    den = Dr * Dr
    den += Di * Di
    zero = den == 0
    if np.any(zero):
        den[zero] = np.inf
    np.divide(1.0, den, out=den)
    eta = np.empty(Dr.shape, dtype=complex)
    eta.real = Dr * den
    eta.imag = Di * den
    eta.imag *= -1.0
    eta *= p[:, None]
    return eta


def per_frequency(lam_c: np.ndarray, c: np.ndarray, C_off: np.ndarray, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """eta (n x n_freq) of (3) by one dense complex solve per frequency, batched over frequencies; C_off may
    hold a diagonal too (it adds to c). A system singular at a frequency of ``w`` is an InputError."""
    n = p.size
    eta = np.empty((n, w.size), dtype=complex)
    step = max(1, _COUPLED_ENTRIES // max(n * n, 1))
    idx = np.arange(n)
    for s in range(0, w.size, step):
        ws = w[s:s + step]
        A = (1j * ws)[:, None, None] * C_off[None, :, :]
        A[:, idx, idx] += lam_c[None, :] - (ws * ws)[:, None] + 1j * c[None, :] * ws[:, None]
        try:
            eta[:, s:s + step] = np.linalg.solve(A, np.broadcast_to(p, (ws.size, n))[..., None])[..., 0].T
        except np.linalg.LinAlgError:
            raise singular_error(ws) from None
    return eta
