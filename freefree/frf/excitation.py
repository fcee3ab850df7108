"""Force excitation: complex amplitudes and the ERD load Ftilde = T'F = {X'F; F_m} of forces at absolute DOF.

A force at a c-set DOF enters only through X'F (its own row is deleted with x_c).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .grid import _finite_number


def complex_amplitude(amplitude: float, phase_deg: float = 0.0, what: str = "frf.excitation") -> complex:
    """A e^{i phase}."""
    a = _finite_number(amplitude, f"{what}.amplitude")
    p = _finite_number(phase_deg, f"{what}.phase_deg")
    return complex(a * np.exp(1j * np.deg2rad(p)))


def erd_load(X: sp.spmatrix, m_rows: np.ndarray, n_dof: int, rows: Sequence[int],
             amplitudes: Sequence[complex] | np.ndarray) -> np.ndarray:
    """Ftilde = T'F = {X'F; F_m} for forces/moments F at absolute DOF ``rows`` (N-set indices).

    ``amplitudes`` has one complex value per row (one load vector, forces acting together; a row listed twice
    adds) or shape (len(rows), n_loads) for several load vectors (columns). A force at a c-set DOF enters
    only through X'F. Returns (R+M,) or (R+M, n_loads), complex.
    """
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    a = np.asarray(amplitudes, dtype=complex)
    one = a.ndim == 1
    a = a.reshape(rows.size, -1)
    if rows.size and (rows.min() < 0 or rows.max() >= n_dof):
        raise InputError(f"frf.excitation: DOF row {int(rows.max())} is outside the model's {n_dof} DOF")
    F = np.zeros((n_dof, a.shape[1]), dtype=complex)
    np.add.at(F, rows, a)
    top = np.asarray(X.T @ F)
    out = np.concatenate([top, F[np.asarray(m_rows)]])
    return out[:, 0] if one else out


def excitation_load(dofs, X: sp.spmatrix, m_rows: np.ndarray, entries: Sequence[dict],
                    what: str = "frf.excitation") -> np.ndarray:
    """Ftilde of a spec list ``[{"dof": [grid, component], "amplitude": A, "phase_deg": p}, ...]``: all the
    forces act together (one load vector). Errors name the entry, e.g. ``frf.excitation[1].dof``."""
    if not entries:
        raise InputError(f"{what}: no excitation given; list at least one force")
    rows, amps = [], []
    for i, e in enumerate(entries):
        tag = f"{what}[{i}]"
        dof = e.get("dof")
        if dof is None or len(dof) != 2:
            raise InputError(f"{tag}.dof: expected [grid, component], got {dof!r}")
        rows.append(dofs.index(int(dof[0]), int(dof[1]), what=f"{tag}.dof"))
        amps.append(complex_amplitude(e.get("amplitude", 1.0), e.get("phase_deg", 0.0), tag))
    return erd_load(X, m_rows, dofs.size, rows, amps)
