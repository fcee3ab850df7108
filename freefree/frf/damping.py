"""Damping: modal damping ratios per mode (constant, table or per mode), the structural coefficient g, the
viscous matrix equivalent to modal damping, and the dense/sparse blocks of a :class:`Bordered` ERD matrix.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..erd import Bordered
from ..errors import InputError
from .grid import _finite_number


def modal_damping(frequencies_hz: Sequence[float], modal: float | None = None,
                  table: Sequence[Sequence[float]] | None = None, per_mode: Sequence[float] | None = None,
                  what: str = "frf.damping") -> np.ndarray:
    """Damping ratio zeta per mode: a constant ``modal``, a ``table`` [[f_hz, zeta], ...] interpolated
    linearly in frequency (constant beyond its ends), or ``per_mode`` values (entry i for mode i; at least one
    per mode). None of them: zero. Negative or non-finite values are an :class:`InputError`."""
    f = np.abs(np.asarray(frequencies_hz, dtype=float).reshape(-1))
    given = [k for k, v in (("modal", modal), ("table", table), ("per_mode", per_mode)) if v is not None]
    if len(given) > 1:
        raise InputError(f"{what}: give one of modal, table or per_mode, not {' and '.join(given)}")
    if modal is not None:
        z = _finite_number(modal, f"{what}.modal")
        if z < 0:
            raise InputError(f"{what}.modal: the damping ratio must be >= 0, got {z}")
        return np.full(f.size, z)
    if table is not None:
        try:
            t = np.asarray(table, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{what}.table: expected rows [frequency_hz, zeta]") from None
        if t.ndim != 2 or t.shape[1] != 2 or t.shape[0] < 1:
            raise InputError(f"{what}.table: expected rows [frequency_hz, zeta], got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise InputError(f"{what}.table: every entry must be finite")
        if np.any(t[:, 1] < 0):
            i = int(np.flatnonzero(t[:, 1] < 0)[0])
            raise InputError(f"{what}.table row {i + 1}: the damping ratio must be >= 0, got {t[i, 1]}")
        if np.any(np.diff(t[:, 0]) <= 0):
            raise InputError(f"{what}.table: frequencies must be strictly increasing")
        return np.interp(f, t[:, 0], t[:, 1])
    if per_mode is not None:
        z = np.asarray(per_mode, dtype=float).reshape(-1)
        if z.size < f.size:
            raise InputError(f"{what}.per_mode: {z.size} values for {f.size} modes; give one per mode")
        if not np.all(np.isfinite(z)):
            raise InputError(f"{what}.per_mode: every value must be finite")
        if np.any(z < 0):
            i = int(np.flatnonzero(z < 0)[0])
            raise InputError(f"{what}.per_mode[{i}]: the damping ratio must be >= 0, got {z[i]}")
        return z[:f.size].copy()
    return np.zeros(f.size)


def structural_damping(g: float, what: str = "frf.damping.structural") -> float:
    """Validated structural damping coefficient g (complex stiffness K (1 + i g)), g >= 0."""
    v = _finite_number(g, what)
    if v < 0:
        raise InputError(f"{what}: the structural damping g must be >= 0, got {v}")
    return v


def modal_damping_matrix(M: Bordered, eigenvalues: np.ndarray, vectors: np.ndarray,
                         zeta: np.ndarray) -> Bordered:
    """The viscous matrix equivalent to modal damping, C = M Phi diag(2 zeta_i w_i) Phi' M (dense; for
    small models and tests). With all modes, Phi' C Phi = diag(2 zeta_i w_i) exactly."""
    lam = np.real(np.asarray(eigenvalues))
    MPhi = M.matvec(np.asarray(vectors, dtype=float))
    Cd = (MPhi * (2.0 * np.asarray(zeta) * np.sqrt(np.abs(lam)))) @ MPhi.T
    return split_bordered(Cd, M.n_r)


def _clean(B: Bordered | None) -> Bordered | None:
    """A Bordered with ndarray (not np.matrix, as a sparse + dense sum gives) or sparse blocks."""
    if B is None:
        return None
    mm = B.mm if sp.issparse(B.mm) else np.asarray(B.mm)
    return Bordered(np.asarray(B.rr), np.asarray(B.rm), np.asarray(B.mr), mm)


def split_bordered(A: np.ndarray, n_r: int) -> Bordered:
    """A dense (R+M)-square ERD matrix as a :class:`Bordered` (dense m-block)."""
    A = np.asarray(A)
    return Bordered(A[:n_r, :n_r].copy(), A[:n_r, n_r:].copy(), A[n_r:, :n_r].copy(), A[n_r:, n_r:].copy())
