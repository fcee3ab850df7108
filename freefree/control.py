"""Pendulum-mode control (docs/method.md section 5).

The rigid-body modes of the ERD system are q = {I_rr; phi_mr} with

    phi_mr = -K_mm^-1 K_mr                                   (equilibrium of the m-set)

Rigid-body force method: the reaction K_rr + K_rm phi_mr must vanish, so

    K_rr' = -K_rm phi_mr = K_rm K_mm^-1 K_mr

Strain-energy method: the strain energy 1/2 [I phi'] Ktilde [I; phi] under rigid motion must vanish,

    K_rr' = -phi' K_mm phi - phi' K_mr - K_rm phi      (= -phi' K_mm phi - 2 phi' K_mr for symmetric K)

Both need one factorization of K_mm. The control moment stiffness is K_rr' - K_rr.

Example: the paper's benchmark beam, c-set at both ends, 2000 N compression: C = 2000 N m.

>>> from freefree.builders.beam2d import planar_beam
>>> from freefree.erd import rigid_body_vectors, erd_transform
>>> import numpy as np
>>> b = planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
>>> X = rigid_body_vectors(b.dofs, [0, 0, 0], [2, 6])
>>> m = np.setdiff1d(np.arange(22), b.dofs.indices([(1, 2), (11, 2)]))
>>> K = erd_transform(b.stiffness + b.geometric_stiffness["dead"], X, m)
>>> c = pendulum_control(K, phi_mr(K))
>>> np.round(c.moment_stiffness, 6).tolist()
[[0.0, 0.0], [0.0, 2000.0]]
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .erd import Bordered
from .errors import InputError, SolverError
from .factor import Factor, FillOrdering, factorize

METHODS = ("force", "strain_energy")


def phi_mr(K: Bordered, *, symmetric: bool | None = None, backend: str = "auto",
           refinement_steps: int = 2, ordering: FillOrdering | None = None, share: Factor | None = None
           ) -> np.ndarray:
    """phi_mr = -K_mm^-1 K_mr: the m-set motion that keeps the m-set in equilibrium under a unit
    rigid motion of each ERD component (one factorization of K_mm, R solves).

    Iterative refinement on the same factor drives the residual K_mr + K_mm phi to round-off: the
    controlled rigid-body stiffness [I phi'] Ktilde' [I; phi] = phi' (K_mr + K_mm phi) is that residual,
    so it sets how close to zero the controlled rigid-body frequencies come. ``ordering``: the fill
    ordering of the shifted factorization of the same m-block (:class:`freefree.factor.FillOrdering`);
    ``share``: that factorization itself, whose symbolic analysis K_mm's factor shares where the patterns
    are the same (:func:`freefree.factor.factorize`)."""
    if symmetric is None:
        symmetric = K.asymmetry() <= 1e-10
    rhs = np.asarray(K.mr, dtype=float)
    try:
        f = factorize(K.mm, symmetric=symmetric, backend=backend, reuse=ordering, share=share)
        phi = -np.asarray(f.solve(rhs)).reshape(rhs.shape)
        last, kmm_norm = np.inf, _norm_inf(K.mm)
        for _ in range(refinement_steps):        # iterative refinement on the same factor
            residual = rhs + np.asarray(K.mm @ phi)
            norm = float(np.abs(residual).max())
            if norm <= _REFINED * _scale(kmm_norm, phi, rhs) or norm > 0.5 * last:    # at round-off: done
                break
            last = norm
            phi -= np.asarray(f.solve(residual)).reshape(rhs.shape)
    except SolverError as exc:
        raise InputError(f"K_mm is singular ({exc}): the c-set does not restrain the model, or the model "
                         "has a mechanism or a load beyond buckling with the c-set fixed") from None
    if not np.all(np.isfinite(phi)):
        raise InputError("K_mm is singular: the c-set does not restrain the model (phi_mr not finite)")
    return phi


_REFINED = 1e-16       # backward error ||K_mr + K_mm phi|| / (||K_mm|| ||phi|| + ||K_mr||) of a converged phi_mr


def _norm_inf(A) -> float:
    """max_i sum_j |A_ij| of a sparse or dense matrix."""
    return float(abs(A).sum(axis=1).max()) if hasattr(A, "tocsr") else float(np.abs(A).sum(axis=1).max())


def _scale(kmm_norm: float, phi: np.ndarray, rhs: np.ndarray) -> float:
    """||K_mm|| ||phi|| + ||K_mr|| (infinity norms): the scale of the residual K_mr + K_mm phi's round-off."""
    return kmm_norm * float(np.abs(phi).max()) + float(np.abs(rhs).max()) + np.finfo(float).tiny


def phi_mr_shifted(K: Bordered, solve_shifted, sigma: float, *, rtol: float = _REFINED,
                   max_iter: int = 30) -> np.ndarray | None:
    """phi_mr from the factor of the *shifted* m-block A_mm = K_mm - sigma M_mm that shift-invert Lanczos
    needs anyway, so that one factorization serves control and eigen solve:

        phi_{k+1} = phi_k - A_mm^-1 (K_mr + K_mm phi_k)

    The error contracts by |sigma| / (mu_1 - sigma) per step (mu_1: lowest eigenvalue of (K_mm, M_mm)),
    so with sigma < 0 it converges whenever K_mm is positive definite. It stops at a backward error
    ||K_mr + K_mm phi|| <= rtol (||K_mm|| ||phi|| + ||K_mr||) or when the residual stops falling (round-off);
    None if it does not converge (then K_mm is factorized directly)."""
    rhs = np.asarray(K.mr, dtype=float)
    phi = -solve_shifted(rhs)
    last, kmm_norm = np.inf, _norm_inf(K.mm)
    for _ in range(max_iter):
        residual = rhs + np.asarray(K.mm @ phi)
        norm = float(np.abs(residual).max())
        scale = _scale(kmm_norm, phi, rhs)
        if not np.isfinite(norm):
            return None
        if norm <= rtol * scale or (norm > 0.5 * last and norm <= 1e-10 * scale):
            return phi
        if norm > 0.5 * last:             # not contracting: K_mm is not positive definite
            return None
        last = norm
        phi = phi - solve_shifted(residual)
    return None


@dataclass
class ControlResult:
    """Control of the pendulum modes, R x R matrices in the spec's ERD-component order."""

    method: str
    krr_before: np.ndarray
    krr_after: np.ndarray
    moment_stiffness: np.ndarray
    krr_after_force: np.ndarray
    krr_after_strain_energy: np.ndarray
    strain_energy_before: np.ndarray      # 1/2 [I phi'] Ktilde [I; phi], R x R, before control
    methods_relative_difference: float

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "krr_before": self.krr_before.tolist(),
            "krr_after": self.krr_after.tolist(),
            "moment_stiffness": self.moment_stiffness.tolist(),
            "strain_energy_before": self.strain_energy_before.tolist(),
            "krr_after_force": self.krr_after_force.tolist(),
            "krr_after_strain_energy": self.krr_after_strain_energy.tolist(),
            "methods_relative_difference": self.methods_relative_difference,
        }


def rigid_body_stiffness(K: Bordered, phi: np.ndarray) -> np.ndarray:
    """[I phi'] Ktilde [I; phi] = K_rr + K_rm phi + phi' K_mr + phi' K_mm phi (R x R)."""
    return K.rr + K.rm @ phi + phi.T @ K.mr + phi.T @ np.asarray(K.mm @ phi)


def pendulum_control(K: Bordered, phi: np.ndarray, method: str = "force") -> ControlResult:
    """K_rr' by the force and the strain-energy methods; ``method`` picks the one applied."""
    if method not in METHODS:
        raise InputError(f"control.method: expected one of {list(METHODS)}, got {method!r}")
    Kmm_phi = np.asarray(K.mm @ phi)
    force = -K.rm @ phi
    energy = -phi.T @ Kmm_phi - phi.T @ K.mr - K.rm @ phi
    scale = max(np.abs(force).max(initial=0.0), np.abs(K.rr).max(initial=0.0),
                (np.abs(K.rm) @ np.abs(phi)).max(initial=0.0), np.finfo(float).tiny)
    diff = float(np.abs(force - energy).max(initial=0.0) / scale)
    after = force if method == "force" else energy
    before = np.array(K.rr, dtype=float)
    return ControlResult(
        method=method, krr_before=before, krr_after=after, moment_stiffness=after - before,
        krr_after_force=force, krr_after_strain_energy=energy,
        strain_energy_before=0.5 * rigid_body_stiffness(K, phi),
        methods_relative_difference=diff)


def controlled(K: Bordered, control: ControlResult) -> Bordered:
    """Ktilde with K_rr replaced by K_rr'."""
    return K.with_rr(control.krr_after)
