"""A system model from substructures: reduce (Craig-Bampton), assemble, and recover interface forces.

The job path of the paper's launcher workflow: each substructure is a full model in absolute coordinates
(optionally reduced to a CB model here) or a CB model as received; :func:`assemble_system` joins them at the
grids they share (:func:`freefree.assembly.assemble`) into one :class:`freefree.analysis.Model` on which the ERD
transformation, pendulum-mode control, the eigen solve and the frequency response run unchanged. The
modal coordinates q of a CB model are scalar points (component 0): rigid motion does not move them, so the
system's geometric rigid-body vectors X_nr are zero there and the ERD transformation is consistent (the
rigid motion of a CB model is u_b = X_b r, q = 0, exactly).

Matrices that travel with a substructure:

- K^g per prestress name (``geometric_stiffness``): reduced with the same T (K^g_red = T' K^g T) and assembled
  by name, so a case's prestress list acts on every substructure that has that name; the follower
  correction K^cor travels the same way under the name "follower_correction" (nonsymmetric, reduced as T' A T);
- viscous damping (absolute, or in CB form): T' C T, plus the CB modal damping diag(2 zeta omega) on q;
  assembled into the system's damping matrix (``frf.damping.viscous``).

Interface force of a CB substructure (:func:`interface_force_otm`): the boundary rows of its equations of
motion give F_b = [M_bb M_bq] xdd + [K_bb K_bq] x (+ [K^g_bb K^g_bq] x for the case's prestress, the
prestressed boundary equilibrium); its resultant about a point p is X_b(p)' F_b (forces for components
1..3, moments about p for 4..6).

Example
-------
>>> import numpy as np
>>> from freefree.dofsets import DofTable
>>> from freefree.substructures import SubstructureInput, assemble_system
>>> spring = np.array([[1.0, -1.0], [-1.0, 1.0]])
>>> a = SubstructureInput("a", DofTable([1, 2], [1, 1], [[0, 0, 0], [1, 0, 0]]), spring, np.eye(2))
>>> b = SubstructureInput("b", DofTable([2, 3], [1, 1], [[1, 0, 0], [2, 0, 0]]), spring, np.eye(2))
>>> assemble_system([a, b]).model.stiffness.toarray()
array([[ 1., -1.,  0.],
       [-1.,  2., -1.],
       [ 0., -1.,  1.]])
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar, Mapping, Optional, Sequence, Union

import numpy as np
import scipy.sparse as sp

from .analysis import CORRECTION, Model
from .assembly import Assembly, Substructure, assemble
from .cb import CBModel, cb_from_matrices, craig_bampton
from .dofsets import DofTable, describe_dof
from .erd import rigid_body_vectors
from .modes import fluid_mass_blocks
from .errors import InputError
from .frf.damping import modal_damping

VISCOUS = "viscous damping"          # the assembly's name of the damping matrices (not a valid K^g name)


@dataclass
class ReduceSettings:
    """Craig-Bampton settings (see :func:`freefree.cb.craig_bampton`)."""

    boundary: Sequence[Sequence[int]]
    n_modes: Optional[int] = None
    cutoff_hz: Optional[float] = None
    residual_dofs: Sequence[Sequence[int]] = ()
    damping: "float | Sequence[float] | None" = None     # zeta: one number or one per kept mode
    output_dofs: Optional[Sequence[Sequence[int]]] = None
    reference_point: Sequence[float] = (0.0, 0.0, 0.0)
    damping_table: Optional[Sequence[Sequence[float]]] = None   # [[f_hz, zeta], ...] at the q frequencies


@dataclass
class SubstructureInput:
    """One substructure as a job supplies it. ``form`` "full": K, M on ``dofs`` in absolute coordinates
    (``reduce``: make it a CB model first); "cb": a CB model whose first ``n_boundary`` rows are the
    boundary DOF and whose remaining rows (component 0 in ``dofs``) are its modal coordinates."""

    name: str
    dofs: DofTable
    K: object
    M: object
    geometric_stiffness: Mapping[str, object] = field(default_factory=dict)
    damping: object = None
    fluid_set: Optional[Sequence[Sequence[int]]] = None
    form: str = "full"
    n_boundary: Optional[int] = None
    reduce: Optional[ReduceSettings] = None
    erd_stiffness: object = None          # (R + n)-square ERD-form addition (full substructures)
    n_erd: int = 0                        # its R
    dtm: object = None                    # form cb: u_o = DTM x at the DOF of ``dtm_dofs``
    dtm_dofs: Optional[DofTable] = None
    modal_rigid: object = None            # form cb: X_q (n_q x 6 about the origin, freefree.cb), if any
    fluid_blocks: Optional[tuple] = None  # form cb: (T' M_f T, T' M_s T) from a reduce job, for mode typing


@dataclass(frozen=True)
class ReducedElsewhere:
    """A full part (``reduce`` given) whose reduction comes made (:class:`ReducedPart`: kept from an earlier
    job, or made by another task), so that its matrices need not be read: what the assembly needs of it
    besides the reduction. Its inputs were checked when the reduction was made (it depends on nothing else,
    see :class:`ReducedPart`)."""

    name: str
    reduce: ReduceSettings
    fluid_set: Optional[Sequence[Sequence[int]]] = None
    n_erd: int = 0
    form: ClassVar[str] = "full"                 # as a SubstructureInput reads: a full part, reduced
    fluid_blocks: ClassVar[None] = None          # (only an uploaded CB model brings stored blocks)


Part = Union[SubstructureInput, ReducedElsewhere]     # what assemble_system takes


@dataclass
class System:
    """The assembled system: ``model`` for freefree.analysis, the ``assembly`` (row maps per substructure, the
    CB models in its substructures) and a summary per substructure."""

    model: Model
    assembly: Assembly
    summaries: dict


def _check_size(sub: SubstructureInput) -> None:
    n = sub.dofs.size
    for what, A in (("stiffness", sub.K), ("mass", sub.M), *((f"geometric_stiffness.{k}", v) for k, v in
                                                            sub.geometric_stiffness.items()),
                    *((("damping", sub.damping),) if sub.damping is not None else ())):
        if A.shape != (n, n):
            raise InputError(f"substructure {sub.name!r}: {what} is {A.shape[0]} x {A.shape[1]}, expected "
                             f"{n} x {n} (its DOF table has {n} DOF)")


FLUID_BLOCK, STRUCTURE_BLOCK = "fluid-set mass block", "structure mass block"   # not K^g names (no spaces)
ERD_NN, ERD_NR, ERD_RN_T = "erd-form nn block", "erd-form nr block", "erd-form rn block transposed"


def checked_erd_form(sub: SubstructureInput) -> sp.csr_matrix:
    """The substructure's ERD-form addition, (R + n)-square in its own DOF order (n: its DOF, or its CB
    coordinates for form "cb"), else an InputError naming the part."""
    A = sp.csr_matrix(sub.erd_stiffness, dtype=float)
    n = sub.dofs.size
    if A.shape != (sub.n_erd + n,) * 2:
        raise InputError(f"substructure {sub.name!r}: erd_stiffness is {A.shape[0]} x {A.shape[1]}, expected "
                         f"(R + n) square = {sub.n_erd + n} (R = {sub.n_erd}, n = {n} DOF)")
    return A


def reduced_erd_form(sub: SubstructureInput, cb: CBModel) -> sp.csr_matrix:
    """The ERD-form addition of a part reduced in the job, in its CB coordinates x = {u_b; q}:

        [[A_rr, A_rn T], [T' A_nr, T' A_nn T]]     ((R + n_b + n_q)-square; T the CB transformation)

    from the blocks that :func:`reduced_cb` reduced with the same T, which it takes out of the CB model (they
    are not matrices of the CB model's own). The ERD-form term is defined on the physical relative motion
    u_n = u - X u_r; the reduced part's is x_n = x - [X_b; X_q] u_r, and T x_n = u_n because T [X_b; X_q] = X
    (the rigid motions the constraint modes miss are in span(Phi): the augmentation of freefree.cb), so the
    congruence with diag(I, T) is the whole transformation, on boundary and interior DOF alike."""
    A, R = checked_erd_form(sub), sub.n_erd
    A_rr = A[:R, :R].toarray()
    nr, rn = cb.projected.pop(ERD_NR), cb.projected.pop(ERD_RN_T).T
    return sp.csr_matrix(np.block([[A_rr, rn], [nr, cb.extra.pop(ERD_NN)]]))


def energy_blocks(sub: SubstructureInput) -> dict:
    """{FLUID_BLOCK: M_f, STRUCTURE_BLOCK: M_s} of a full substructure (:func:`freefree.modes.fluid_mass_blocks`
    of its fluid set; without one, M_f = 0 and M_s = M), so that the system's mode typing can go through a
    reduction: T' M_f T, T' M_s T carry the block energies of the recovered physical motion."""
    rows = sub.dofs.indices(sub.fluid_set, what=f"substructure {sub.name!r} fluid_set") if sub.fluid_set else []
    M_f, M_s = fluid_mass_blocks(sub.M, np.asarray(rows, dtype=np.int64))
    return {FLUID_BLOCK: M_f, STRUCTURE_BLOCK: M_s}


def reduced_cb(sub: SubstructureInput, backend: str = "auto", blocks: bool = False) -> CBModel:
    """The CB model of a full substructure (``sub.reduce``): K, M, every K^g and the viscous damping
    reduced with one T = [[I, 0], [Psi_ib, Phi_iq]]; modal damping zeta on the kept modes, given (one number or
    one per mode) or frequency-dependent, zeta_q = zeta(f_q) interpolated in ``damping_table`` at each q
    coordinate's fixed-interface frequency f_q = sqrt(K_qq) / (2 pi) (:func:`freefree.frf.modal_damping`), so
    B_qq = diag(2 zeta(f_q) omega_q). With ``blocks`` the fluid and structure mass blocks
    (:func:`energy_blocks`) are reduced with the same T."""
    r = sub.reduce
    extra = dict(sub.geometric_stiffness)
    if sub.damping is not None:
        extra[VISCOUS] = sub.damping
    if blocks:
        extra.update(energy_blocks(sub))
    columns = None
    if sub.erd_stiffness is not None:            # A = [[A_rr, A_rn], [A_nr, A_nn]] in (R + n)
        A, R = checked_erd_form(sub), sub.n_erd
        extra[ERD_NN] = A[R:, R:]
        columns = {ERD_NR: A[R:, :R], ERD_RN_T: A[:R, R:].T}
    try:
        cb = craig_bampton(sub.K, sub.M, sub.dofs, r.boundary, n_modes=r.n_modes, cutoff_hz=r.cutoff_hz,
                           residual_dofs=list(r.residual_dofs) or None, extra_matrices=extra,
                           damping=r.damping, output_dofs=r.output_dofs, reference_point=r.reference_point,
                           backend=backend, name=sub.name, columns=columns)
        if r.damping_table is not None:
            if r.damping is not None:
                raise InputError("give damping or damping_table, not both")
            cb.damping = modal_damping(cb.frequencies_hz, table=r.damping_table, what="reduce.damping_table")
    except InputError as exc:
        raise InputError(f"substructure {sub.name!r}: {exc}") from None
    return cb


@dataclass
class ReducedPart:
    """What reducing one full part in a job gives: its CB model (the ERD-form blocks taken out of it) and,
    for a part with an ``erd_stiffness``, that addition in the CB coordinates. It depends only on the part's
    matrices, its reduce settings, its fluid set and ERD form, the backend and ``blocks`` (whether the system
    types modes by mass blocks), so it can be computed apart (another process) and kept for a later job."""

    cb: CBModel
    erd_form: Optional[sp.csr_matrix] = None


def reduce_part(sub: SubstructureInput, backend: str = "auto", blocks: bool = False) -> ReducedPart:
    """Reduce the full part ``sub`` (its ``reduce`` settings): :func:`reduced_cb` and, with an
    ``erd_stiffness``, :func:`reduced_erd_form`; what :func:`assemble_system` does to each such part."""
    _check_size(sub)
    cb = reduced_cb(sub, backend, blocks=blocks)
    return ReducedPart(cb, None if sub.erd_stiffness is None else reduced_erd_form(sub, cb))


def needs_blocks(subs: Sequence[Part]) -> bool:
    """Whether the system's modes are typed by mass blocks carried through the reductions (a fluid set
    inside a reduced part, or a received part's stored blocks): then every reduction carries its blocks."""
    return any((s.fluid_set and s.reduce is not None) or s.fluid_blocks is not None for s in subs)


def received_cb(sub: SubstructureInput) -> CBModel:
    """A CB model as uploaded: boundary rows first (physical DOF), then one scalar point per modal
    coordinate (component 0); K^g and damping in the same CB coordinates."""
    nb, n = int(sub.n_boundary), sub.dofs.size
    if nb > n:
        raise InputError(f"substructure {sub.name!r}: n_boundary = {nb} but the DOF table has {n} DOF")
    comp = sub.dofs.component
    if np.any(comp[:nb] == 0):
        r = int(np.flatnonzero(comp[:nb] == 0)[0])
        raise InputError(f"substructure {sub.name!r}: DOF-table row {r + 1} "
                         f"({describe_dof(sub.dofs.grid[r], 0)}) is a scalar point among the {nb} boundary "
                         "DOF; the boundary DOF come first")
    if np.any(comp[nb:] != 0):
        r = nb + int(np.flatnonzero(comp[nb:] != 0)[0])
        raise InputError(f"substructure {sub.name!r}: DOF-table row {r + 1} "
                         f"({describe_dof(sub.dofs.grid[r], comp[r])}) follows the {nb} boundary DOF but is "
                         "not a scalar point (component 0) of a modal coordinate")
    ref = sub.dofs.xyz[nb] if n > nb else sub.dofs.xyz[:nb].mean(axis=0)
    cb = cb_from_matrices(sub.K, sub.M, sub.dofs.subset(np.arange(nb)), reference_point=ref, name=sub.name)
    if sub.dtm is not None:
        D = np.asarray(sub.dtm.toarray() if sp.issparse(sub.dtm) else sub.dtm, dtype=float)
        if D.ndim != 2 or D.shape != (sub.dtm_dofs.size, n):
            raise InputError(f"substructure {sub.name!r}: dtm is {D.shape}, expected {sub.dtm_dofs.size} rows (its "
                             f"DOF table dtm_dofs) x {n} columns (the CB model's DOF)")
        cb.dtm, cb.output_dofs = D, sub.dtm_dofs
    if sub.modal_rigid is not None:
        Xq = np.asarray(sub.modal_rigid.toarray() if sp.issparse(sub.modal_rigid) else sub.modal_rigid, dtype=float)
        if Xq.shape != (n - nb, 6):
            raise InputError(f"substructure {sub.name!r}: modal_rigid is {Xq.shape}, expected {n - nb} x 6 (one row "
                             "per modal coordinate, the six rigid-body motions about the origin)")
        if not np.all(np.isfinite(Xq)):
            raise InputError(f"substructure {sub.name!r}: modal_rigid contains NaN or Inf")
        cb.rigid_q = Xq
    cb.extra = {k: np.asarray(v.toarray() if sp.issparse(v) else v, dtype=float)
                for k, v in sub.geometric_stiffness.items()}
    if sub.damping is not None:
        D = sub.damping
        cb.extra[VISCOUS] = np.asarray(D.toarray() if sp.issparse(D) else D, dtype=float)
    return cb


def cb_damping(cb: CBModel) -> Optional[np.ndarray]:
    """The CB model's viscous damping matrix: T' C T of the substructure's damping (if any) plus the modal
    damping of the kept modes, B_qq = diag(2 zeta omega); None when it has neither."""
    B = cb.extra.get(VISCOUS)
    if cb.damping is not None:
        B = cb.damping_matrix() + (0.0 if B is None else B)
    return B


def _assembly_entry(sub: Part, backend: str, blocks: bool,
                    reduced: Optional[ReducedPart] = None) -> tuple[Substructure, Optional[CBModel],
                                                                    Optional[sp.csr_matrix]]:
    """The substructure as the assembly takes it, its CB model (if reduced) and its ERD-form addition in
    the coordinates the assembly maps (if any); with ``blocks`` it carries its fluid and structure mass
    blocks (reduced with the CB model's T where it is reduced). ``reduced``: the part's reduction made
    already (:func:`reduce_part`, with the same ``blocks``), used instead of reducing it here; a
    :class:`ReducedElsewhere` part has no other."""
    if isinstance(sub, ReducedElsewhere):
        if reduced is None:
            raise ValueError(f"substructure {sub.name!r}: its reduction was not given")
        return _reduced_entry(sub.name, reduced, blocks)
    _check_size(sub)
    if sub.form == "cb" and sub.fluid_set:
        raise InputError(f"substructure {sub.name!r}: a fluid_set needs the physical fluid DOF, which an uploaded "
                         "CB model does not have; give the full part with reduce")
    if sub.form == "full" and sub.reduce is None:
        extra = dict(sub.geometric_stiffness)
        if sub.damping is not None:
            extra[VISCOUS] = sub.damping
        if blocks:
            extra.update(energy_blocks(sub))
        erd_form = None if sub.erd_stiffness is None else checked_erd_form(sub)
        return Substructure(name=sub.name, K=sub.K, M=sub.M, dofs=sub.dofs, extra=extra), None, erd_form
    if sub.form == "full":
        return _reduced_entry(sub.name, reduced if reduced is not None else reduce_part(sub, backend, blocks), blocks)
    cb = received_cb(sub)
    erd_form = None if sub.erd_stiffness is None else checked_erd_form(sub)
    B = cb_damping(cb)
    extra = {} if B is None else {VISCOUS: B}
    if blocks:          # its stored blocks; none: all of it is structure
        M_f, M_s = sub.fluid_blocks if sub.fluid_blocks is not None else (np.zeros_like(cb.M), cb.M)
        for what, A in (("fluid_block", M_f), ("structure_block", M_s)):
            if A.shape != cb.M.shape:
                raise InputError(f"substructure {sub.name!r}: {what} is {A.shape[0]} x {A.shape[1]}, expected "
                                 f"{cb.M.shape[0]} x {cb.M.shape[1]} (its CB coordinates)")
            if not np.all(np.isfinite(A.data if sp.issparse(A) else A)):
                raise InputError(f"substructure {sub.name!r}: {what} contains NaN or Inf")
        extra.update({FLUID_BLOCK: M_f, STRUCTURE_BLOCK: M_s})
    return Substructure(name=sub.name, cb=cb, extra=extra), cb, erd_form


def _reduced_entry(name: str, part: ReducedPart, blocks: bool) -> tuple[Substructure, CBModel,
                                                                         Optional[sp.csr_matrix]]:
    """A part reduced in the job as the assembly takes it: a copy of its CB model (the blocks leave its
    extra matrices, and a kept reduction may serve again), its damping, and with ``blocks`` its mass blocks
    (the system's, not the CB model's own matrices)."""
    cb = replace(part.cb, extra=dict(part.cb.extra), name=name)
    B = cb_damping(cb)
    extra = {} if B is None else {VISCOUS: B}
    if blocks:
        extra.update({k: cb.extra.pop(k) for k in (FLUID_BLOCK, STRUCTURE_BLOCK) if k in cb.extra})
    return Substructure(name=name, cb=cb, extra=extra), cb, part.erd_form


def _summary(sub: Part, cb: Optional[CBModel], rows: np.ndarray) -> dict:
    out = {"form": sub.form if sub.reduce is None else "full, reduced in the job", "n_dof": int(rows.size)}
    if cb is not None:
        out["cb"] = cb.summary()
    return out


def assemble_system(subs: Sequence[Part], *, backend: str = "auto",
                    position_tol: float = 1e-6, reduced: Optional[Mapping[str, ReducedPart]] = None) -> System:
    """Reduce what asks for it, then assemble every substructure at its shared grids (ids and coordinates
    must agree, else an InputError names the grid); K^g assembled per prestress name, damping summed.
    ``reduced``: part name -> its reduction made already (:func:`reduce_part` with ``blocks`` =
    :func:`needs_blocks` of ``subs``), for the parts reduced elsewhere or kept from an earlier job; each
    :class:`ReducedElsewhere` part must have one."""
    if not subs:
        raise InputError("substructures: none given")
    entries, cbs, erd_forms = [], {}, []
    # a fluid set inside a reduced part: type the modes from mass blocks carried through the reduction
    blocks = needs_blocks(subs)
    for sub in subs:
        entry, cb, erd_form = _assembly_entry(sub, backend, blocks, (reduced or {}).get(sub.name))
        entries.append(entry)
        if cb is not None:
            cbs[sub.name] = cb
        if erd_form is not None:
            erd_forms.append((sub.name, sub.n_erd, erd_form))
    asm = assemble(entries, position_tol=position_tol)
    extra = dict(asm.extra)
    damping = extra.pop(VISCOUS, None)
    correction = extra.pop(CORRECTION, None)          # K^cor travels as a named matrix, like K^g
    fluid_blocks = (extra.pop(FLUID_BLOCK), extra.pop(STRUCTURE_BLOCK)) if blocks else None
    fluid = [tuple(map(int, d)) for s in subs for d in (s.fluid_set or [])]
    for s in subs:
        if s.fluid_set and isinstance(s, SubstructureInput):
            s.dofs.indices(s.fluid_set, what=f"substructure {s.name!r} fluid_set")
    model = Model(dofs=asm.dofs, mass=asm.M, stiffness=asm.K, geometric_stiffness=extra, damping=damping,
                  follower_correction=correction, fluid_set=None if blocks else (fluid or None),
                  fluid_blocks=fluid_blocks, erd_stiffness=erd_form_sum(erd_forms, asm),
                  modal_rigid=asm.modal_rigid,
                  labels={"mass": "assembled mass", "stiffness": "assembled stiffness"})
    summaries = {s.name: _summary(s, cbs.get(s.name), asm.maps[s.name]) for s in subs}
    return System(model, asm, summaries)


def erd_form_sum(parts: Sequence[tuple[str, int, sp.csr_matrix]], assembly: Assembly) -> Optional[sp.csr_matrix]:
    """The substructures' ERD-form additions, (name, R, (R + n_s)-square matrix in the part's assembly
    coordinates: its DOF, or its CB coordinates), scattered into one (R + N)-square matrix of the system:
    rows/columns 0..R-1 stay, R + k goes to R + (system row of the part's coordinate k)."""
    if not parts:
        return None
    R = parts[0][1]
    n = assembly.dofs.size
    rr, cc, vv = [], [], []
    for name, R_s, A in parts:
        if R_s != R:
            raise InputError(f"substructure {name!r}: its erd_stiffness has R = {R_s} ERD components, "
                             f"another substructure's has {R}")
        A = sp.coo_matrix(A)
        where = np.concatenate([np.arange(R), R + assembly.maps[name]])
        rr.append(where[A.row]), cc.append(where[A.col]), vv.append(A.data)
    return sp.csr_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=(R + n, R + n))


def interface_force_otm(assembly: Assembly, name: str, n_dof: int, component: int, *,
                        point: Optional[Sequence[float]] = None, prestress: Sequence[str] = (),
                        viscous: bool = False) -> dict:
    """OTM rows (1 x n_dof, on the system's absolute DOF) of the resultant interface force of the CB
    substructure ``name``: r_j = X_b(p)[:, j]' F_b with F_b = [M_bb M_bq] xdd + ([K_bb K_bq] + sum over the
    case's prestress of [K^g_bb K^g_bq]) x. Component 1..3: force; 4..6: moment about p (default: the CB
    model's reference point). With ``viscous`` (the response uses the damping matrices) the damping force
    [B_bb B_bq] xd joins (B = T' C T + diag(2 zeta omega), :func:`cb_damping`; its b rows are those of C).
    Structural damping i g K is not in it. Returns {"acceleration": A, "displacement": D[, "velocity": V]}
    for :func:`freefree.frf.otm_output` (the terms add)."""
    sub = assembly.substructures.get(name)
    if sub is None or sub.cb is None:
        have = sorted(k for k, v in assembly.substructures.items() if v.cb is not None)
        raise InputError(f"interface force: {name!r} is not a CB substructure of the system (CB substructures: "
                         f"{have})")
    if int(component) not in range(1, 7):
        raise InputError(f"interface force of {name!r}: component must be 1..6, got {component}")
    cb = sub.cb
    nb = cb.n_boundary
    p = cb.reference_point if point is None else np.asarray(point, dtype=float)
    x_b = rigid_body_vectors(cb.boundary, p, (int(component),)).toarray()[:, 0]
    K_b = cb.ltm_displacement.copy()
    for key in prestress:
        if key in cb.extra:
            K_b = K_b + cb.extra[key][:nb]
    rows = assembly.maps[name]

    def row(block: np.ndarray) -> sp.csr_matrix:
        out = np.zeros((1, n_dof))
        out[0, rows] = x_b @ block
        return sp.csr_matrix(out)
    terms = {"acceleration": row(cb.ltm_acceleration), "displacement": row(K_b)}
    B = sub.extra.get(VISCOUS) if viscous else None
    if B is not None:
        terms["velocity"] = row(np.asarray(B)[:nb])
    return terms


def substructure_dof_otm(assembly: Assembly, name: str, n_dof: int, dof: Sequence[int]) -> sp.csr_matrix:
    """OTM row (1 x n_dof) of a physical DOF of substructure ``name``: for a CB model, its DTM row
    (u_o = [Psi_ib Phi_iq] x for an interior DOF, a unit row for a boundary DOF) scattered to the system rows
    of the substructure's coordinates; for a full substructure, the unit row of the DOF."""
    sub = assembly.substructures.get(name)
    if sub is None:
        raise InputError(f"substructure_dof: no substructure named {name!r} (have {sorted(assembly.substructures)})")
    g, c = int(dof[0]), int(dof[1])
    rows = assembly.maps[name]
    row = np.zeros(len(rows))
    if sub.cb is None:
        row[sub.dofs.index(g, c, what=f"substructure_dof of {name!r}")] = 1.0
    elif sub.cb.output_dofs is not None and sub.cb.output_dofs.has(g, c):
        row = sub.cb.dtm[sub.cb.output_dofs.index(g, c)]
    elif sub.cb.boundary.has(g, c):
        row[sub.cb.boundary.index(g, c)] = 1.0
    else:
        why = "it was uploaded in CB form, without a data-recovery matrix" if sub.cb.dtm is None else \
            "the DOF is not among its output DOF"
        raise InputError(f"substructure_dof: {describe_dof(g, c)} is not a boundary DOF of the CB model {name!r} "
                         f"and cannot be recovered ({why})")
    A = np.zeros((1, n_dof))
    A[0, rows] = row
    return sp.csr_matrix(A)


__all__ = ["ReducedPart", "ReducedElsewhere", "Part", "reduce_part", "needs_blocks", "substructure_dof_otm",
           "erd_form_sum", "ReduceSettings", "SubstructureInput", "System", "reduced_cb", "received_cb", "cb_damping",
           "assemble_system", "interface_force_otm", "VISCOUS"]
