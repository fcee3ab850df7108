"""Deflation of a controlled ERD system's rigid-body modes from its shift-invert eigen solve.

After pendulum control the rigid-body vectors Q = {I_rr; phi_mr} are exact null vectors of Ktilde: the
reaction K_rr' + K_rm phi_mr and the equilibrium K_mr + K_mm phi_mr both vanish (docs/method.md section 5).
In shift-invert they are eigenvectors of C = (K - sigma M)^-1 M with nu = -1/sigma, larger than an elastic
mode's nu_j = 1/(lambda_j - sigma) by about lambda_j / |sigma| (10^5 on a solid at 1 Hz of shift). A Krylov
solver that carries them resolves the elastic eigenvalues only to about eps times that ratio (they then
vary by 1e-9 from run to run with the rounding of the threaded solves) and spends passes on them. So the
Krylov solver works on the M-orthogonal complement of span Q,

    Q_o = Q L^-T  (L L' = Q' M Q, so Q_o' M Q_o = I),   P = I - Q_o Q_o' M,   C_P = P C,

for the n_modes - R lowest elastic modes (C maps span Q to itself, so P C = C P, self-adjoint in the
M-inner product like C), and the rigid-body modes are the Rayleigh-Ritz pairs of span Q,

    (Q_o' K Q_o) y = lambda y,   q = Q_o y      (lambda at round-off: K Q = 0).

Example: a free two-mass chain (k = 1, masses 1) has the rigid mode {1, 1} and lambda = 2:

>>> import numpy as np
>>> from freefree.erd import Bordered
>>> K = Bordered(np.array([[1.0]]), np.array([[-1.0]]), np.array([[-1.0]]), np.array([[1.0]]))
>>> M = Bordered(np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), np.eye(1))
>>> d = RigidDeflation.of(K, M, np.array([[1.0], [1.0]]))
>>> lam, V = d.rigid_pairs()
>>> bool(abs(lam[0]) < 1e-15), np.allclose(d.project(np.array([1.0, -1.0])), [1.0, -1.0])
(True, True)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from .erd import Bordered

# K Q_o is round-off when max|K Q_o| <= NULL_TOL max|K| max|Q_o| (a controlled solid: about 1e-19)
NULL_TOL = 1e-9


@dataclass
class RigidDeflation:
    """An M-orthonormal basis Q_o of known null vectors of K, M Q_o and K Q_o (round-off)."""

    Q: np.ndarray
    MQ: np.ndarray
    KQ: np.ndarray

    @classmethod
    def of(cls, K: Bordered, M: Bordered, null_vectors: np.ndarray) -> "RigidDeflation | None":
        """The deflation of ``null_vectors`` (n x R), or None when they are not null vectors of K to round-off
        (see NULL_TOL) or not independent in the M-inner product: then nothing is deflated."""
        Q = np.asarray(null_vectors, dtype=float)
        if Q.ndim != 2 or Q.shape[0] != K.shape[0] or not Q.shape[1]:
            return None
        MQ = M.matvec(Q)
        G = Q.T @ MQ
        try:
            L = np.linalg.cholesky(0.5 * (G + G.T))
        except np.linalg.LinAlgError:
            return None
        Qo = la.solve_triangular(L, Q.T, lower=True).T
        MQo = la.solve_triangular(L, MQ.T, lower=True).T
        KQo = K.matvec(Qo)
        if np.abs(KQo).max() > NULL_TOL * _max_abs(K) * np.abs(Qo).max():
            return None
        return cls(Qo, MQo, KQo)

    @property
    def size(self) -> int:
        return self.Q.shape[1]

    def project(self, X: np.ndarray) -> np.ndarray:
        """P X = X - Q_o (Q_o' M X): X without its components along the null vectors."""
        return X - self.Q @ (self.MQ.T @ X)

    def rigid_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The Rayleigh-Ritz pairs of span Q_o: eigenvalues (round-off) and M-orthonormal vectors."""
        Kq = self.Q.T @ self.KQ
        lam, Y = np.linalg.eigh(0.5 * (Kq + Kq.T))
        return lam, self.Q @ Y


class DeflatedShiftInvert:
    """P (K - sigma M)^-1 on top of a shift-invert operator: what a Krylov solver applies to find the modes
    M-orthogonal to the deflated ones (the projection after every solve removes what rounding puts back)."""

    def __init__(self, op, deflation: RigidDeflation):
        self.op = op
        self.deflation = deflation
        self.sigma = op.sigma

    @property
    def solve_seconds(self) -> float:
        return self.op.solve_seconds

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self.deflation.project(self.op.solve(b))


def _max_abs(K: Bordered) -> float:
    mm = K.mm.data if sp.issparse(K.mm) else np.asarray(K.mm)
    return float(max(np.abs(K.rr).max(initial=0.0), np.abs(K.rm).max(initial=0.0),
                     np.abs(K.mr).max(initial=0.0), np.abs(mm).max(initial=0.0)))
