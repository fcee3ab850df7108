"""One analysis of a free-free model: ERD transformation, prestress cases, control and modes.

This is the code path every job takes (CLI, worker, validation suite, benchmarks):

1. :func:`prepare` checks the matrices, builds X_nr about the ERD point, checks the c-set, and
   ERD-transforms each matrix once (docs/method.md section 4): Mtilde, Ktilde of the elastic K and of each
   prestress matrix (the transformation is linear, so a case's Ktilde is the sum of transformed parts).
2. :func:`analyse_case` sums the case's stiffness, reports the residual forces ||K X_nr|| and moments
   X'KX, controls the pendulum modes (docs/method.md section 5) and solves the lowest modes.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from . import checks, frf
from threadpoolctl import threadpool_limits

from .control import controlled, pendulum_control, phi_mr, phi_mr_shifted
from .dofsets import DofTable, describe_dof
from .eigen import (EigenSolution, initial_shift, lowest_modes, rigid_subspace_eigenvalues,
                    uses_dense, uses_ggev)
from .factor import FillOrdering, choose_backend
from .shift_invert import BorderedShiftInvert
from .erd import (Bordered, RigidBodyMass, absolute_shapes, erd_form_addition, erd_transform,
                  free_rigid_motion, rigid_body_mass_properties, rigid_body_vectors, rigid_transfer,
                  validate_components)
from .errors import InputError
from .modes import block_energy_fraction, fluid_energy_fraction, mode_table

CORRECTION = "follower_correction"   # prestress name of K^cor


@dataclass
class Model:
    """A model in absolute coordinates (n-set in DOF-table order)."""

    dofs: DofTable
    mass: "np.ndarray | sp.spmatrix"
    stiffness: "np.ndarray | sp.spmatrix"
    geometric_stiffness: dict = field(default_factory=dict)      # name -> K^g (e.g. "dead", "follower")
    follower_correction: "np.ndarray | sp.spmatrix | None" = None  # K^cor
    erd_mass: "np.ndarray | sp.spmatrix | None" = None           # (R+N)-square ERD-form additions
    erd_stiffness: "np.ndarray | sp.spmatrix | None" = None
    damping: "np.ndarray | sp.spmatrix | None" = None             # viscous damping C (absolute)
    fluid_set: list | None = None                                 # [(grid, component)] of the f-set
    fluid_blocks: tuple | None = None     # (M_f, M_s) instead of fluid_set: fluid and structure block masses
    modal_rigid: "sp.spmatrix | None" = None  # N x 6 rigid-body rows of CB modal coordinates, about the origin
    labels: dict = field(default_factory=dict)                    # matrix key -> name used in errors


@dataclass
class ErdSettings:
    point: Sequence[float] = (0.0, 0.0, 0.0)
    components: Sequence[int] = (1, 2, 3, 4, 5, 6)
    cset: Sequence[Sequence[int]] = ()


@dataclass
class EigenSettings:
    n_modes: int = 10
    method: str = "auto"            # auto | dense | lanczos
    backend: str = "auto"           # auto | pardiso | superlu
    shift_hz: float = 1.0           # sigma = 1.25 min(lambda_RR, 0) - (2 pi shift_hz)^2
    rigid_tol_hz: float = 1e-3      # below this a mode is rigid
    tol: float = 0.0                # relative Ritz residual at convergence (0: the solver's default)
    shape_dofs: Sequence[Sequence[int]] = ()  # absolute mode shapes xbar = T q at these DOF
    left_vectors: bool = True       # nonsymmetric cases: the left modes too (a modal FRF needs them)
    algorithm: str = "auto"         # auto | block (block Krylov-Schur) | arpack (eigsh); see eigen.KrylovSettings
    block_size: int | None = None   # vectors per pass over the factor (None: from n_modes)
    threads: int | None = None      # BLAS/MKL threads during the solve (None: all; the Krylov loop keeps OpenBLAS on 1)
    refine: bool = True             # nonsymmetric cases: refine the modes double precision leaves uncertain (freefree.refinement)


@dataclass
class CaseSpec:
    name: str = "default"
    prestress: Sequence[str] = ()
    control: bool = True
    control_method: str = "force"


@dataclass
class ErdModel:
    """A model after the ERD transformation, ready for any number of cases."""

    model: Model
    components: tuple[int, ...]
    point: np.ndarray
    X: sp.csr_matrix
    c_rows: np.ndarray
    m_rows: np.ndarray
    M: Bordered
    K: Bordered
    parts: dict[str, Bordered]
    part_asymmetry: dict[str, float]
    rigid_body_mass: RigidBodyMass
    seconds: float
    C: Bordered | None = None            # viscous damping, ERD-transformed like the stiffness
    # the fill ordering of the model's last sparse factorization of an m-block: the next one (K_mm, another
    # case, a lower shift) skips the ordering when its pattern lies within (freefree.factor.FillOrdering)
    fill_ordering: FillOrdering | None = field(default=None, repr=False)

    def remember_ordering(self, factor) -> None:
        """Keep ``factor``'s fill ordering for the model's later factorizations."""
        self.fill_ordering = getattr(factor, "fill_ordering", None) or self.fill_ordering

    def stiffness(self, prestress: Sequence[str]) -> tuple[Bordered, float]:
        K = self.K
        asym = self.part_asymmetry["stiffness"]
        for name in prestress:
            if name not in self.parts:
                known = sorted(self.parts) or ["none supplied"]
                raise InputError(f"case prestress {name!r}: no such matrix in the model "
                                 f"(available: {', '.join(known)})")
            K = K + self.parts[name]
            asym = max(asym, self.part_asymmetry[name])
        return K, asym


def _check_model(model: Model) -> dict[str, object]:
    n = model.dofs.size
    named = {"mass": model.mass, "stiffness": model.stiffness}
    for key, value in model.geometric_stiffness.items():
        named[f"geometric_stiffness.{key}"] = value
    if model.follower_correction is not None:
        named["follower_correction"] = model.follower_correction
    if model.damping is not None:
        named["damping"] = model.damping
    for key, A in named.items():
        label = model.labels.get(key, key)
        checks.check_square(A, label, n)
        checks.check_finite(A, label)
    checks.check_mass(model.mass, model.labels.get("mass", "mass"))
    return named


def _one_storage(model: Model, named: dict[str, object]) -> Model:
    """All matrices in one storage: CSR when any input is sparse or the model is larger than the dense eigen
    path takes (an .npy stiffness beside an .mtx mass, or a big dense upload), else dense arrays."""
    from .eigen import DENSE_MAX
    sparse = any(sp.issparse(A) for A in named.values()) or model.dofs.size > DENSE_MAX
    conv = (lambda A: sp.csr_matrix(A, dtype=float)) if sparse else \
        (lambda A: A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float))
    opt = (lambda A: None if A is None else conv(A))
    return Model(dofs=model.dofs, mass=conv(model.mass), stiffness=conv(model.stiffness),
                 geometric_stiffness={k: conv(v) for k, v in model.geometric_stiffness.items()},
                 follower_correction=opt(model.follower_correction), erd_mass=model.erd_mass,
                 erd_stiffness=model.erd_stiffness, damping=opt(model.damping), fluid_set=model.fluid_set,
                 fluid_blocks=model.fluid_blocks, modal_rigid=model.modal_rigid, labels=model.labels)


def _symmetric(model: Model, key: str, A):
    return checks.symmetric_input(A, model.labels.get(key, key), checks.MUST_BE_SYMMETRIC)


def _symmetric_inputs(model: Model) -> Model:
    """The model with K, M, the damping and every K^g but the followers' checked symmetric (round-off
    removed: the symmetric solvers then serve every case without a follower load)."""
    return replace(model, stiffness=_symmetric(model, "stiffness", model.stiffness),
                   mass=_symmetric(model, "mass", model.mass),
                   damping=None if model.damping is None else _symmetric(model, "damping", model.damping),
                   geometric_stiffness={k: A if checks.is_follower(k) else _symmetric(model, f"geometric_stiffness.{k}", A)
                                        for k, A in model.geometric_stiffness.items()})


def prepare(model: Model, erd: ErdSettings) -> ErdModel:
    """Check inputs, build X_nr and the c-set, and ERD-transform every matrix once."""
    t0 = time.perf_counter()
    model = _symmetric_inputs(_one_storage(model, _check_model(model)))
    comps = validate_components(erd.components)
    X = rigid_body_vectors(model.dofs, erd.point, comps)
    if model.modal_rigid is not None:         # CB modal coordinates that move under the rigid motions
        X = (X + sp.csr_matrix(model.modal_rigid @ rigid_transfer(erd.point, comps))).tocsr()
    if not len(erd.cset):
        raise InputError("erd.cset: the c-set is empty; list the DOF fixed to the rigid reference frame "
                         f"(at least {len(comps)}, e.g. a statically determinate support)")
    c_rows = model.dofs.indices(erd.cset, what="erd.cset")
    m_rows = np.setdiff1d(np.arange(model.dofs.size), c_rows)
    R, n = len(comps), model.dofs.size
    M = erd_transform(model.mass, X, m_rows)
    if model.erd_mass is not None:
        M = M + erd_form_addition(model.erd_mass, R, n, m_rows, "erd_mass")
    rbm = rigid_body_mass_properties(M.rr, comps)        # refuses an ERD component without mass
    free = free_rigid_motion(X, c_rows, comps, model.dofs)
    if free is not None:
        raise InputError(f"erd.cset does not restrain the rigid motion {free}: the c-set DOF "
                         f"{[describe_dof(model.dofs.grid[i], model.dofs.component[i]) for i in c_rows]} "
                         "do not fix it; add DOF that move under it")
    K = erd_transform(model.stiffness, X, m_rows)
    parts: dict[str, Bordered] = {}
    asym: dict[str, float] = {"stiffness": checks.asymmetry(model.stiffness)}
    for key, A in model.geometric_stiffness.items():
        parts[key] = erd_transform(A, X, m_rows)
        asym[key] = checks.asymmetry(A)
    if model.follower_correction is not None:
        parts[CORRECTION] = erd_transform(model.follower_correction, X, m_rows)
        asym[CORRECTION] = checks.asymmetry(model.follower_correction)
    if model.erd_stiffness is not None:
        K = K + erd_form_addition(model.erd_stiffness, R, n, m_rows, "erd_stiffness")
        asym["stiffness"] = max(asym["stiffness"], checks.asymmetry(model.erd_stiffness))
    C = None if model.damping is None else erd_transform(model.damping, X, m_rows)
    return ErdModel(model, comps, np.asarray(erd.point, float), X, c_rows, m_rows, M, K, parts, asym, rbm,
                    time.perf_counter() - t0, C)


def residuals(erd_model: ErdModel, prestress: Sequence[str]) -> dict:
    """Residual forces ||K X_r|| of each rigid-body vector and residual moments X'KX of the case."""
    model, X = erd_model.model, erd_model.X
    parts = [model.stiffness] + [model.follower_correction if name == CORRECTION
                                 else model.geometric_stiffness[name] for name in prestress]
    KX = sum(_dense(A @ X) for A in parts)          # (K + sum K^g) X without forming the sum
    return {
        "force_norm": {str(c): float(np.linalg.norm(KX[:, j])) for j, c in enumerate(erd_model.components)},
        "moments": np.asarray(erd_model.X.T @ KX).tolist(),
    }


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def fluid_fractions(erd_model: ErdModel, vectors: np.ndarray) -> np.ndarray | None:
    """The fluid kinetic-energy fraction of each mode (None without a fluid set): from the f-set rows of the
    absolute mass, or from the model's ``fluid_blocks`` (M_f, M_s) where reduced substructures carry them."""
    model = erd_model.model
    if model.fluid_blocks is None and not model.fluid_set:
        return None
    xbar = absolute_shapes(vectors, erd_model.X, erd_model.m_rows, np.arange(model.dofs.size))
    if model.fluid_blocks is not None:
        return block_energy_fraction(*model.fluid_blocks, xbar)
    return fluid_energy_fraction(model.mass, xbar, model.dofs.indices(model.fluid_set, what="fluid_set"))


@dataclass
class CaseResult(Mapping):
    """One analysed prestress case: ``report``, the JSON-ready table of the case (residuals, control block,
    mode table, solver block), which the result also reads as (``result["modes"]``); ``solution``, the eigen
    solution (right and left modes) and ``stiffness``, the (controlled) Ktilde the modes belong to, which the
    frequency response of the case reuses."""

    report: dict
    solution: EigenSolution
    stiffness: Bordered

    def __getitem__(self, key: str):
        return self.report[key]

    def __iter__(self):
        return iter(self.report)

    def __len__(self) -> int:
        return len(self.report)

    @property
    def symmetric(self) -> bool:
        return bool(self.report["symmetric"])

    @property
    def prestress(self) -> list[str]:
        return list(self.report["prestress"])

    @property
    def modes(self) -> list[dict]:
        return self.report["modes"]


def analyse_case(erd_model: ErdModel, case: CaseSpec, eigen: EigenSettings) -> CaseResult:
    """Control and modes of one prestress case (:class:`CaseResult`)."""
    t0 = time.perf_counter()
    K, asym = erd_model.stiffness(case.prestress)
    symmetric = asym <= checks.SYMMETRY_TOL
    out: dict = {"name": case.name, "prestress": list(case.prestress), "symmetric": symmetric,
                 "stiffness_asymmetry": asym, "residual": residuals(erd_model, case.prestress)}
    n = K.shape[0]
    operator, phi_shared = None, False
    if not uses_dense(n, eigen.n_modes, eigen.method) and (symmetric or not uses_ggev(n, eigen.n_modes)):
        # one factorization of A_mm = K_mm - sigma M_mm serves phi_mr, the control and the eigen solve. The
        # shift of an uncontrolled case comes from the Rayleigh-Ritz eigenvalues of the bare rigid vectors
        # {I; 0} (known before any factorization; those of {I; phi_mr}, which the shift rule takes, are
        # checked against it below)
        bare = None if case.control else rigid_subspace_eigenvalues(K, erd_model.M, np.zeros((n - K.n_r, K.n_r)))
        sigma = initial_shift(bare, eigen.shift_hz)
        with threadpool_limits(limits=eigen.threads):
            operator = BorderedShiftInvert(K, erd_model.M, sigma, choose_backend(eigen.backend),
                                           symmetric=symmetric, ordering=erd_model.fill_ordering)
            erd_model.remember_ordering(operator.factor)
            phi = phi_mr_shifted(K, operator.solve_mm, sigma)
            phi_shared = phi is not None
        if phi is None:       # too slow a contraction, or K_mm not positive definite: factorize it directly,
            # on the shifted factor's symbolic analysis where the patterns agree; the shifted factor stays
            phi = phi_mr(K, symmetric=symmetric, backend=eigen.backend, ordering=erd_model.fill_ordering,
                         share=operator.factor)
    else:
        phi = phi_mr(K, symmetric=symmetric, backend=eigen.backend, ordering=erd_model.fill_ordering)
    # Rayleigh-Ritz on the rigid subspace: bounds of the pendulum eigenvalues that place the shift (of the
    # symmetric part, for a nonsymmetric K: there they only guide it)
    lam_rr = rigid_subspace_eigenvalues(K, erd_model.M, phi)
    discarded = operator is not None and not case.control and \
        initial_shift(lam_rr, eigen.shift_hz) < operator.sigma
    if discarded:             # the shift rule wants a lower shift than the bare estimate gave: factorize anew
        operator = None
    if case.control:
        ctrl = pendulum_control(K, phi, case.control_method)
        out["control"] = ctrl.to_dict()
        K = controlled(K, ctrl)
        lam_rr = None   # the controlled rigid subspace has zero eigenvalues
        if operator is not None:
            operator = operator.with_rr(K, erd_model.M)
    out["rigid_subspace_eigenvalues"] = None if lam_rr is None else lam_rr.tolist()
    # controlled: the rigid-body modes {I; phi_mr} are null vectors of K, deflated from a sparse solve
    rigid = np.vstack([np.eye(K.n_r), phi]) if case.control and symmetric else None
    sol = lowest_modes(K, erd_model.M, eigen.n_modes, symmetric=symmetric, lambda_rr=lam_rr,
                       shift_hz=eigen.shift_hz, method=eigen.method, backend=eigen.backend, tol=eigen.tol,
                       operator=operator, left_vectors=eigen.left_vectors, algorithm=eigen.algorithm,
                       block=eigen.block_size, threads=eigen.threads, ordering=erd_model.fill_ordering,
                       null_vectors=rigid, refine=eigen.refine)
    # the shifted factor (one more per shift retry), plus a direct one of K_mm unless phi_mr came from it
    shifted = 0 if sol.solver.get("method") in ("dense", "dense-general") else \
        1 + int(sol.solver.get("shift_retries", 0))
    sol.solver["factorizations"] = shifted + (0 if phi_shared else 1) + int(discarded)
    fluid = fluid_fractions(erd_model, sol.vectors)
    out["modes"] = mode_table(sol, erd_model.M, erd_model.components, rigid_tol_hz=eigen.rigid_tol_hz,
                              fluid_fraction=fluid)
    rigid = [m["frequency_hz"] for m in out["modes"] if m["type"] == "rigid"]
    out["rigid_mode_frequencies_hz"] = rigid
    out["max_rigid_frequency_hz"] = max(rigid) if rigid else None
    out["solver"] = sol.solver
    if sol.is_complex:
        out["complex_eigenvalues"] = True
    if eigen.shape_dofs:
        rows = erd_model.model.dofs.indices(eigen.shape_dofs, what="eigen.shape_dofs")
        xbar = absolute_shapes(sol.vectors, erd_model.X, erd_model.m_rows, rows)
        out["mode_shapes"] = {"dofs": [list(map(int, d)) for d in eigen.shape_dofs],
                              "values": np.real(xbar).T.tolist()}
    out["seconds"] = time.perf_counter() - t0
    return CaseResult(out, sol, K)


@dataclass
class FrfSettings:
    """Frequency response of a case (see freefree.frf); dicts in the job spec's form."""

    frequencies: dict
    excitation: list
    outputs: list                  # {"name", "dof" | "otm" (matrix), "quantity", "unit"}
    damping: dict = field(default_factory=dict)   # modal | table | per_mode, structural, viscous
    method: str = "modal"          # modal | direct
    residual_vectors: bool = True
    max_points: int = frf.DEFAULT_MAX_POINTS
    backend: str = "auto"
    chunk: tuple[int, int] | None = None   # (i, n): solve only chunk i of n of the grid


def _frf_outputs(erd_model: ErdModel, specs: Sequence[dict], prestress: Sequence[str] = ()) -> list:
    """The case's outputs; an ``otm`` that is a function (an interface force whose recovery includes the
    case's reduced K^g rows) is called with the case's prestress list."""
    dofs, n = erd_model.model.dofs, erd_model.model.dofs.size
    outs = []
    for o in specs:
        quantity, unit = o.get("quantity", "acceleration"), o.get("unit", "")
        otm = o.get("otm")
        if callable(otm):
            outs.append(frf.otm_output(o["name"], otm(list(prestress)), n, quantity, unit))
        elif otm is not None:
            outs.append(frf.otm_output(o["name"], otm, n, quantity, unit))
        else:
            outs.append(frf.dof_output(o["name"], dofs, o["dof"], quantity, unit))
    return outs


def analyse_frf(erd_model: ErdModel, case_result: CaseResult, settings: FrfSettings) -> dict:
    """The ``frf`` block of a case: excitation Ftilde = T'F, outputs recovered through xbar = T q, by modal
    superposition on the case's modes (with residual vectors) or by a direct solve per frequency."""
    sol, K, M = case_result.solution, case_result.stiffness, erd_model.M
    d = settings.damping
    natural = [m["frequency_hz"] for m in case_result.modes if m["type"] not in ("rigid", "unstable")]
    fs = dict(settings.frequencies)
    clustered = fs.pop("clustered", False)
    freqs = frf.frequency_grid(start=fs.get("start"), stop=fs.get("stop"), count=fs.get("count"),
                               spacing=fs.get("spacing", "linear"), values=fs.get("values"),
                               clustered_about=natural if clustered else None,
                               points_per_mode=fs.get("points_per_mode", 7),
                               damping=d.get("modal") or 0.01, max_points=settings.max_points)
    if settings.chunk is not None:
        i, n = settings.chunk
        parts = frf.frequency_chunks(freqs, n)
        freqs = parts[i] if i < len(parts) else freqs[:0]
    F = frf.excitation_load(erd_model.model.dofs, erd_model.X, erd_model.m_rows, settings.excitation)
    outputs = _frf_outputs(erd_model, settings.outputs, case_result.prestress)
    rec = frf.recovery(outputs, erd_model.X, erd_model.m_rows)
    C = None
    if d.get("viscous"):
        if erd_model.C is None:
            raise InputError("frf.damping.viscous: the model has no damping matrix (model.damping)")
        C = erd_model.C
    g = d.get("structural") or 0.0
    if settings.method == "modal":
        mode_hz = [m["frequency_hz"] for m in case_result.modes]
        zeta = frf.modal_damping(mode_hz, modal=d.get("modal"), table=d.get("table"), per_mode=d.get("per_mode"))
        if not case_result.symmetric:            # follower prestress: right and left modes
            if sol.left_vectors is None:
                raise InputError("frf.method: the modal superposition of this nonsymmetric case needs its left "
                                 f"modes ({sol.solver.get('left_vectors', 'not computed')}); use method 'direct'")
            resp = frf.biorthogonal_response(sol.eigenvalues, sol.vectors, sol.left_vectors, M, K, F, freqs, zeta,
                                             residual=settings.residual_vectors, structural_g=g, C=C,
                                             backend=settings.backend)
        else:
            resp = frf.modal_response(sol.eigenvalues, sol.vectors, M, K, F, freqs, zeta,
                                      residual_vectors=settings.residual_vectors, structural_g=g, C=C,
                                      backend=settings.backend)
        values, info = resp.recover(rec), dict(resp.info)
    elif settings.method == "direct":
        if d.get("table") is not None or d.get("per_mode") is not None:
            raise InputError("frf.damping: the direct method takes modal (as structural g = 2 zeta), structural "
                             "or viscous damping, not a table or per-mode values")
        values, info = frf.direct_response(K, M, F, freqs, rec, C=C, structural_g=g,
                                           zeta_equivalent=d.get("modal"), backend=settings.backend)
        info = {"method": "direct", "modes_used": None, **info}
    else:
        raise InputError(f"frf.method: expected modal or direct, got {settings.method!r}")
    return frf.frf_block(freqs, frf.output_curves(outputs, values, freqs), info)


__all__ = ["Model", "ErdSettings", "EigenSettings", "CaseSpec", "CaseResult", "ErdModel", "FrfSettings", "prepare",
           "analyse_case", "analyse_frf"]
