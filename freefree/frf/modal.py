"""Modal superposition of equation (1) of :mod:`freefree.frf`: the uncoupled basis (kept modes and residual
vectors), the modal response of a symmetric system and the bi-orthogonal one of a nonsymmetric system.

Modal superposition on mass-normalised modes phi_i (phi_i' M phi_j = delta_ij, phi_i' K phi_i = lambda_i),
q = sum_i phi_i eta_i, uncoupled:

    eta_i = phi_i' Ftilde / (lambda_i (1 + i g) - w^2 + 2 i zeta_i w_i w),   w_i = sqrt(|lambda_i|)    (2)

The formula holds unchanged for the rigid modes (lambda ~ 0 after control) and for unstable pendulum modes
(lambda < 0, uncontrolled). A viscous C is projected, C_r = Phi' C Phi; if it is diagonal it adds to
2 zeta_i w_i, otherwise the modal equations are coupled: :mod:`~freefree.frf.coupled` splits off the modes
it leaves uncoupled and solves the others reduced once to first-order (state-space) form, or per frequency.

Residual vectors (modal truncation augmentation): the static response to the excitation shape that the kept
modes miss. K is singular (rigid modes) or indefinite (pendulum modes), so the load is first freed of the
kept modes' part and then solved with a shift sigma below every eigenvalue (K - sigma M positive definite):

    F_flex = F - M Phi (Phi' F),   psi = (K - sigma M)^-1 F_flex
           = sum over truncated j of phi_j (phi_j' F) / (lambda_j - sigma)

psi is made M-orthogonal to the kept modes (twice, for round-off) and M-orthonormal among the residual
vectors; the small Ritz problem (psi' K psi) v = lambda v re-diagonalises them, so the augmented basis
[Phi, psi V] stays uncoupled (Phi' K psi = Lambda Phi' M psi = 0) and equation (2) applies to every column.
Damping of a residual vector: the zeta of the highest kept mode (documented choice).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from ..erd import Bordered
from ..errors import InputError
from .coupled import CoupledSolver, coupled_solver, per_frequency, uncoupled_coordinates
from .damping import _clean, structural_damping
from .direct import _BorderedComplexSolve
from .grid import TWO_PI
from .outputs import Recovery

_CHUNK_ENTRIES = 1 << 17          # modal coordinates per frequency chunk (2 MiB: stays in cache, measured)


@dataclass
class ModalBasis:
    """Uncoupled basis: M-orthonormal columns with diagonal K (kept modes, then residual vectors)."""

    eigenvalues: np.ndarray
    vectors: np.ndarray
    zeta: np.ndarray
    n_modes: int
    n_residual: int
    info: dict = field(default_factory=dict)


def _as_real_modes(eigenvalues, vectors) -> tuple[np.ndarray, np.ndarray]:
    lam = np.asarray(eigenvalues)
    V = np.asarray(vectors)
    if np.iscomplexobj(lam) or np.iscomplexobj(V):
        if np.abs(np.imag(lam)).max(initial=0) > 1e-9 * max(np.abs(lam).max(initial=0), 1.0) or \
                np.abs(np.imag(V)).max(initial=0) > 1e-9 * max(np.abs(V).max(initial=0), 1e-300):
            raise InputError("frf.method: modal superposition needs real modes; this case has complex modes "
                             "(nonsymmetric stiffness, follower correction of an open structure): use "
                             "method 'direct'")
        lam, V = np.real(lam), np.real(V)
    if V.ndim != 2 or V.shape[1] != lam.size:
        raise InputError(f"frf: {lam.size} eigenvalues but mode vectors of shape {V.shape}")
    return lam.astype(float), V.astype(float)


def _shifted_solve(K: Bordered, M: Bordered, sigma: float, B: np.ndarray, backend: str) -> np.ndarray:
    """(K - sigma M)^-1 B for real B (columns); sigma below every eigenvalue, so the matrix is definite."""
    if K.is_sparse:
        from ..shift_invert import BorderedShiftInvert
        from ..factor import choose_backend
        op = BorderedShiftInvert(K, M, sigma, choose_backend(backend))
        return np.asarray(op.solve(B)).reshape(B.shape)
    A = K.to_dense() - sigma * M.to_dense()
    try:
        return la.solve(0.5 * (A + A.T), B, assume_a="pos")
    except la.LinAlgError:
        return la.solve(A, B)


def residual_vectors(K: Bordered, M: Bordered, eigenvalues: np.ndarray, vectors: np.ndarray,
                     shapes: np.ndarray, *, shift_hz: float = 1.0, backend: str = "auto",
                     drop_tol: float = 1e-8) -> np.ndarray:
    """Residual vectors (modal truncation augmentation) for the excitation ``shapes`` (real, (R+M) x s).

        F_flex = F - M Phi (Phi' F),  psi = (K - sigma M)^-1 F_flex,  sigma = 1.25 min(lambda, 0) - (2 pi shift_hz)^2

    then psi is M-orthogonalised against Phi (twice) and M-orthonormalised. A shape the kept modes already
    carry (||F_flex|| below ``drop_tol`` ||F||) or that depends on the others is dropped. Returns (R+M) x p."""
    lam, Phi = _as_real_modes(eigenvalues, vectors)
    B = np.asarray(shapes, dtype=float).reshape(Phi.shape[0], -1)
    B = B[:, np.linalg.norm(B, axis=0) > 0]
    if B.shape[1] == 0:
        return np.zeros((Phi.shape[0], 0))
    F_flex = B - M.matvec(Phi @ (Phi.T @ B)) if Phi.shape[1] else B
    F_flex = F_flex[:, np.linalg.norm(F_flex, axis=0) > drop_tol * np.linalg.norm(B, axis=0)]
    if F_flex.shape[1] == 0:                               # the kept modes carry the whole load
        return np.zeros((Phi.shape[0], 0))
    sigma = 1.25 * min(float(lam.min(initial=0.0)), 0.0) - (TWO_PI * shift_hz) ** 2
    psi = _shifted_solve(K, M, sigma, F_flex, backend)
    norm0 = np.sqrt(np.abs(np.einsum("ij,ij->j", psi, M.matvec(psi))))
    for _ in range(2):                                     # M-orthogonal to the kept modes
        if Phi.shape[1]:
            psi = psi - Phi @ (Phi.T @ M.matvec(psi))
    G = psi.T @ M.matvec(psi)
    G = 0.5 * (G + G.T)
    w, U = np.linalg.eigh(G)
    keep = w > (drop_tol ** 2) * max(float(norm0.max(initial=0.0)) ** 2, np.finfo(float).tiny)
    if not np.any(keep):
        return np.zeros((Phi.shape[0], 0))
    psi = psi @ (U[:, keep] / np.sqrt(w[keep]))            # M-orthonormal among themselves
    if Phi.shape[1]:                                       # one more pass after the rotation
        psi = psi - Phi @ (Phi.T @ M.matvec(psi))
    return psi


def modal_basis(eigenvalues: np.ndarray, vectors: np.ndarray, zeta: np.ndarray, *, K: Bordered | None = None,
                M: Bordered | None = None, shapes: np.ndarray | None = None, shift_hz: float = 1.0,
                backend: str = "auto") -> ModalBasis:
    """Kept modes, augmented by residual vectors of ``shapes`` when given (needs K and M).

    The residual vectors are re-diagonalised by the Ritz problem (psi' K psi) v = lambda_p v (psi' M psi = I)
    so the basis stays uncoupled; their damping is the zeta of the highest kept mode."""
    lam, Phi = _as_real_modes(eigenvalues, vectors)
    z = np.asarray(zeta, dtype=float).reshape(-1)
    if z.size != lam.size:
        raise InputError(f"frf.damping: {z.size} damping ratios for {lam.size} modes")
    if np.any(z < 0) or not np.all(np.isfinite(z)):
        raise InputError("frf.damping: damping ratios must be finite and >= 0")
    if shapes is None:
        return ModalBasis(lam, Phi, z, lam.size, 0, {"residual_vector_damping": None})
    if K is None or M is None:
        raise InputError("frf.residual_vectors: K and M of the ERD system are needed")
    psi = residual_vectors(K, M, lam, Phi, shapes, shift_hz=shift_hz, backend=backend)
    if psi.shape[1] == 0:
        return ModalBasis(lam, Phi, z, lam.size, 0, {"residual_vector_damping": None})
    Kp = psi.T @ K.matvec(psi)
    Kp = 0.5 * (Kp + Kp.T)
    lam_p, V = np.linalg.eigh(Kp)
    z_res = float(z[-1]) if z.size else 0.0
    vec = np.hstack([Phi, psi @ V])
    return ModalBasis(np.concatenate([lam, lam_p]), vec, np.concatenate([z, np.full(lam_p.size, z_res)]),
                      lam.size, lam_p.size,
                      {"residual_vector_damping": "zeta of the highest kept mode", "residual_zeta": z_res,
                       "residual_frequencies_hz": (np.sqrt(np.abs(lam_p)) / TWO_PI).tolist()})


def _excitation_shapes(F: np.ndarray) -> np.ndarray:
    F = np.asarray(F)
    F2 = F.reshape(F.shape[0], -1)
    cols = [np.real(F2)]
    if np.iscomplexobj(F2) and np.abs(np.imag(F2)).max(initial=0) > 0:
        cols.append(np.imag(F2))
    return np.hstack(cols)


def _real_times_complex(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B for real A and complex B as one real matrix product on B's interleaved (re, im) storage
    (half the flops of a complex product)."""
    if np.iscomplexobj(A):
        return A @ B
    B = np.ascontiguousarray(B, dtype=complex)
    return np.ascontiguousarray(A @ B.view(np.float64)).view(complex)


@dataclass
class ModalResponse:
    """Modal coordinates of (1) on an uncoupled basis; outputs are recovered without forming q."""

    basis: ModalBasis
    modal_force: np.ndarray        # Phi' Ftilde (nb,)
    freqs_hz: np.ndarray
    structural_g: float = 0.0
    C_offdiag: np.ndarray | None = None    # coupled viscous part of Phi' C Phi (None: uncoupled)
    c_diag: np.ndarray | None = None       # diagonal of Phi' C Phi added to 2 zeta w
    info: dict = field(default_factory=dict)
    coupling_tol: float = 1e-10            # entries of C_offdiag up to this times _coupling_scale couple nothing
    coupled_method: str = "auto"           # see freefree.frf.coupled.coupled_solver (its solver)
    _solver: CoupledSolver | None = field(default=None, init=False, repr=False, compare=False)

    def _diag_terms(self) -> tuple[np.ndarray, np.ndarray]:
        b = self.basis
        lam_c = b.eigenvalues * (1.0 + 1j * self.structural_g)
        c = 2.0 * b.zeta * np.sqrt(np.abs(b.eigenvalues))
        if self.c_diag is not None:
            c = c + self.c_diag
        return lam_c, c

    def coupled(self) -> CoupledSolver:
        """The solver of the coupled modal equations for this response's grid, built once (the state-space
        reduction or the per-frequency solve, :func:`~freefree.frf.coupled.coupled_solver`); its choice is
        recorded in ``info``."""
        if self._solver is None:
            lam_c, c = self._diag_terms()
            drop = self.coupling_tol * _coupling_scale(self.c_diag, self.C_offdiag)
            self._solver = coupled_solver(lam_c, c, self.C_offdiag, self.modal_force, TWO_PI * self.freqs_hz,
                                          drop=drop, solver=self.coupled_method)
            self.info.update(self._solver.info)
        return self._solver

    def coordinates(self, freqs_hz: np.ndarray | None = None) -> np.ndarray:
        """eta (nb x n_freq), equation (2); the coupled solver when C couples the modes."""
        f = self.freqs_hz if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
        w = TWO_PI * f
        if self.C_offdiag is not None:
            return self.coupled().coordinates(w)
        lam_c, c = self._diag_terms()
        return uncoupled_coordinates(lam_c, c, self.modal_force, w)     # lambda = 0 at 0 Hz: zero response

    def displacements(self, S) -> np.ndarray:
        """Z = S q = (S Phi) eta (n_s x n_freq), in frequency chunks: eta is never all in memory, and a
        chunk's temporaries stay in cache (about 2x faster than one pass at 500 modes x 2000 frequencies)."""
        SB = np.asarray(S @ self.basis.vectors)
        nb = self.basis.vectors.shape[1]
        f = self.freqs_hz
        step = max(1, _CHUNK_ENTRIES // max(nb, 1))
        if step >= f.size:
            return _real_times_complex(SB, self.coordinates(f))
        out = np.empty((SB.shape[0], f.size), dtype=complex)
        for s in range(0, f.size, step):
            out[:, s:s + step] = _real_times_complex(SB, self.coordinates(f[s:s + step]))
        return out

    def q(self) -> np.ndarray:
        """The whole ERD response q = Phi eta ((R+M) x n_freq; memory-heavy for big models)."""
        return self.displacements(sp.identity(self.basis.vectors.shape[0], format="csr"))

    def recover(self, rec: Recovery) -> list[np.ndarray]:
        """Per output (n_out x n_freq) complex, see :class:`Recovery`."""
        return rec.combine(self.displacements(rec.S), self.freqs_hz)


def _coupling_scale(c_diag: np.ndarray | None, C_offdiag: np.ndarray | None) -> float:
    """The scale of Phi' C Phi the coupling tolerance is relative to: its largest entry."""
    return max(float(np.abs(c_diag).max(initial=0.0)) if c_diag is not None else 0.0,
               float(np.abs(C_offdiag).max(initial=0.0)) if C_offdiag is not None else 0.0, np.finfo(float).tiny)


def modal_response(eigenvalues: np.ndarray, vectors: np.ndarray, M: Bordered, K: Bordered, F: np.ndarray,
                   freqs_hz: np.ndarray, zeta: np.ndarray, *, residual_vectors: bool = False,
                   structural_g: float = 0.0, C: Bordered | None = None, shift_hz: float = 1.0,
                   backend: str = "auto", coupling_tol: float = 1e-10,
                   coupled_method: str = "auto") -> ModalResponse:
    """Modal superposition of (1) on the modes (``eigenvalues``, mass-normalised ``vectors``) of the ERD
    system (K, M), for one load vector Ftilde ``F`` ((R+M,), complex) and damping ratios ``zeta`` per mode.

    ``residual_vectors``: augment with the residual vectors of Re F and Im F (:func:`modal_basis`).
    ``C``: a viscous ERD matrix, projected Phi' C Phi; diagonal (off-diagonal below ``coupling_tol`` of the
    diagonal) it adds to 2 zeta w, else the modal equations are solved coupled (``coupled_method``: the solver of
    :func:`~freefree.frf.coupled.coupled_solver`; the solver is built here, so ``info`` says which runs)."""
    g = structural_damping(structural_g)
    M, K, C = _clean(M), _clean(K), _clean(C)
    F = np.asarray(F)
    if F.ndim != 1:
        raise InputError(f"frf.excitation: one load vector (R+M,) expected, got shape {F.shape}")
    lam, Phi = _as_real_modes(eigenvalues, vectors)
    if F.shape[0] != Phi.shape[0]:
        raise InputError(f"frf.excitation: load vector has {F.shape[0]} rows, the ERD system {Phi.shape[0]}")
    shapes = _excitation_shapes(F) if residual_vectors else None
    basis = modal_basis(lam, Phi, zeta, K=K, M=M, shapes=shapes, shift_hz=shift_hz, backend=backend)
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    p = basis.vectors.T @ F
    off = cdiag = None
    coupled = False
    if C is not None:
        Cr = basis.vectors.T @ C.matvec(basis.vectors)
        d = np.diag(Cr).copy()
        o = Cr - np.diag(d)
        cdiag = d
        if np.abs(o).max(initial=0.0) > coupling_tol * _coupling_scale(d, o):
            off, coupled = o, True
    info = {"method": "modal", "modes_used": basis.n_modes, "residual_vectors_used": basis.n_residual,
            "structural_g": g, "viscous_coupled": coupled, **basis.info}
    resp = ModalResponse(basis, p, f, g, off, cdiag, info, coupling_tol, coupled_method)
    if coupled:
        resp.coupled()
    return resp


@dataclass
class BiorthogonalResponse:
    """Modal superposition of a nonsymmetric ERD system (follower prestress) on its right modes Phi and left
    modes Psi, bi-orthonormal (Psi' M Phi = I, Psi' K Phi = Lambda):

        (Lambda (1 + i g) - w^2 I + i w (2 zeta_i w_i + Psi' C Phi)) eta = Psi' Ftilde,   q = Phi eta + r,

    w_i = sqrt(|Re lambda_i|); with ``residual`` the static residual flexibility of the cut-off modes
    r = (K - sigma M)^-1 F - Phi (Lambda - sigma I)^-1 Psi' F (zero when every mode is kept) is added to q."""

    eigenvalues: np.ndarray
    right: np.ndarray
    modal_force: np.ndarray
    zeta: np.ndarray
    freqs_hz: np.ndarray
    structural_g: float = 0.0
    C_modal: np.ndarray | None = None
    residual: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def coordinates(self, w: np.ndarray) -> np.ndarray:
        """eta (k x n_freq) at circular frequencies ``w``; coupled solves per frequency (batched,
        :func:`~freefree.frf.coupled.per_frequency`) when C couples the modes."""
        lam = self.eigenvalues * (1.0 + 1j * self.structural_g)
        c = 2.0 * self.zeta * np.sqrt(np.abs(self.eigenvalues.real))
        if self.C_modal is None:
            D = lam[:, None] - (w * w)[None, :] + 1j * c[:, None] * w[None, :]
            D[D == 0] = np.inf                   # lambda = 0 exactly at 0 Hz: no (undefined) response
            return self.modal_force[:, None] / D
        return per_frequency(lam, c, self.C_modal, self.modal_force, w)

    def displacements(self, S) -> np.ndarray:
        """Z = S q (n_s x n_freq) in frequency chunks (eta is never all in memory)."""
        SB = np.asarray(S @ self.right)
        w = TWO_PI * self.freqs_hz
        step = max(1, _CHUNK_ENTRIES // max(SB.shape[1], 1))
        out = np.empty((SB.shape[0], w.size), dtype=complex)
        for s in range(0, w.size, step):
            out[:, s:s + step] = SB @ self.coordinates(w[s:s + step])
        if self.residual is not None:
            out += np.asarray(S @ self.residual).reshape(-1, 1)
        return out

    def recover(self, rec: "Recovery") -> list[np.ndarray]:
        return rec.combine(self.displacements(rec.S), self.freqs_hz)


def biorthogonal_response(eigenvalues: np.ndarray, right: np.ndarray, left: np.ndarray, M: Bordered, K: Bordered,
                          F: np.ndarray, freqs_hz: np.ndarray, zeta: np.ndarray, *, residual: bool = False,
                          structural_g: float = 0.0, C: Bordered | None = None, shift_hz: float = 1.0,
                          backend: str = "auto") -> BiorthogonalResponse:
    """:class:`BiorthogonalResponse` of the nonsymmetric system (K, M) for the load Ftilde ``F``."""
    from ..eigen import initial_shift
    g = structural_damping(structural_g)
    lam = np.asarray(eigenvalues, dtype=complex)
    Phi, Psi = np.asarray(right, dtype=complex), np.asarray(left, dtype=complex)
    F = np.asarray(F, dtype=complex)
    if F.ndim != 1 or F.shape[0] != Phi.shape[0]:
        raise InputError(f"frf.excitation: one load vector of {Phi.shape[0]} rows (the ERD system) expected, got "
                         f"shape {F.shape}")
    z = np.asarray(zeta, dtype=float).reshape(-1)
    if z.size != lam.size or np.any(z < 0) or not np.all(np.isfinite(z)):
        raise InputError(f"frf.damping: {z.size} damping ratios for {lam.size} modes, each finite and >= 0")
    p = Psi.T @ F
    Cm = None if C is None else Psi.T @ np.asarray(C.matvec(Phi))
    r = None
    if residual:
        from ..factor import choose_backend
        sigma = initial_shift(lam.real, shift_hz)
        solver = _BorderedComplexSolve(K + M * (-sigma), False, choose_backend(backend))
        r = solver.solve(F) - Phi @ (p / (lam - sigma))
    info = {"method": "modal", "modes_used": int(lam.size), "residual_vectors_used": 0,
            "residual_flexibility": bool(residual), "structural_g": g, "nonsymmetric": True,
            "basis": "right and left modes, bi-orthonormal"}
    return BiorthogonalResponse(lam, Phi, p, z, np.asarray(freqs_hz, dtype=float).reshape(-1), g, Cm, r, info)
