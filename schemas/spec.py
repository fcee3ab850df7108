"""The job spec: what a client asks freefree to compute (JSON contract, extend, do not break).

Matrices are referenced by ``{"path": ...}`` (CLI; relative to the spec file's folder) or ``{"id": ...}``
(service uploads). Without ``cases`` there is one case "default" with every supplied geometric stiffness
(and the follower correction) and the top-level control setting.

Two job types (``type``):

- ``analysis`` (the default): one ``model``, or ``substructures`` (full models and/or Craig-Bampton models,
  reduced in the job or uploaded in CB form) assembled at their shared grids into the system; then ERD,
  control, modes and frequency response per case.
- ``reduce``: one substructure with a ``reduce`` block; the job reduces it to a CB model, checks it, and
  stores the CB matrices as new matrices (service: new ids; CLI: files) that later jobs reference with
  ``"form": "cb"``.
- ``liquid``: the fluid builder (``liquid``): the mass and stiffness of the liquid in a tank on a grid or on a
  beam's cross-sections, stored as new matrices with their DOF table (the w DOF of the structure, then the
  free-surface grids) and a ready ``substructures`` entry (with its fluid set) for a later job.
"""
from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, ClassVar, Literal, Optional, Union

from pydantic import Discriminator, Field, Tag, TypeAdapter, field_validator, model_validator

from schemas.parts import MAX_HZ, DofRef, Hz, LiquidSpec, MatrixRef, ModelSpec, Point, Strict, SubstructureSpec

class ErdSpec(Strict):
    point: Point = (0.0, 0.0, 0.0)
    components: list[int] = Field(default_factory=lambda: [1, 2, 3, 4, 5, 6], min_length=1, max_length=6)
    cset: list[DofRef] = Field(..., min_length=1, description="DOF fixed to the rigid reference frame")

    @field_validator("components")
    @classmethod
    def _components(cls, v):
        if len(set(v)) != len(v) or any(c < 1 or c > 6 for c in v):
            raise ValueError(f"expected distinct ERD components in 1..6, got {v}")
        return v


class ControlSpec(Strict):
    enabled: bool = True
    method: Literal["force", "strain_energy"] = "force"


class ShapesSpec(Strict):
    """Absolute mode shapes xbar = T q of the first ``modes`` modes of every case at every grid (at most
    ``max_grids``, chosen evenly over the model), stored beside the result as a binary download."""
    modes: int = Field(10, ge=1, le=5000, description="the first k modes (at most eigen.n_modes)")
    max_grids: int = Field(20_000, ge=1, le=1_000_000, description="decimated to this many grids, spread evenly")


class EigenSpec(Strict):
    n_modes: int = Field(10, ge=1, le=5000)
    method: Literal["auto", "dense", "lanczos"] = "auto"
    backend: Literal["auto", "pardiso", "superlu"] = "auto"
    shift_hz: float = Field(1.0, gt=0, le=MAX_HZ, description="sigma = 1.25 min(lambda_RR, 0) - (2 pi shift_hz)^2")
    rigid_tol_hz: float = Field(1e-3, gt=0, le=1.0, description="modes below this frequency are rigid (at most "
                                "1 Hz: a larger tolerance would type pendulum modes rigid and hide their instability)")
    tol: float = Field(0.0, ge=0, description="relative Ritz residual at convergence of the sparse eigen "
                       "solver (0: its default, 1e-12)")
    refine: bool = Field(True, description="follower (nonsymmetric) cases: refine each mode whose eigenvalue "
                         "double precision leaves uncertain (eps kappa_i above 1e-9) by Newton's method with "
                         "extended-precision residuals; what was done is in the case's solver.refinement")
    shape_dofs: list[DofRef] = Field(default_factory=list,
                                     description="absolute mode shapes xbar = T q at these DOF")
    shapes: Optional[ShapesSpec] = Field(None, description="mode shapes at every grid, as a download "
                                         "(GET /v1/jobs/{id}/shapes?case=NAME)")


class CaseSpec(Strict):
    name: str = Field(..., min_length=1, max_length=200)
    prestress: list[str] = Field(default_factory=list,
                                 description="names of geometric_stiffness entries and/or 'follower_correction'")
    control: Optional[bool] = Field(None, description="default: control.enabled")


# a damping ratio or loss factor at most this (10: ten times critical, far past any structure's)
MAX_DAMPING = 10.0


class FrequencySpec(Strict):
    start: Optional[Hz] = None
    stop: Optional[float] = Field(None, gt=0, le=MAX_HZ)
    count: Optional[int] = Field(None, ge=1)
    spacing: Literal["linear", "log"] = "linear"
    values: Optional[list[Hz]] = Field(None, description="explicit frequencies in Hz")
    clustered: bool = Field(False, description="add points clustered about the case's natural frequencies in "
                            "the band (Nastran FREQ3-like), so a lightly damped peak is resolved")
    points_per_mode: int = Field(7, ge=1, le=50)

    @model_validator(mode="after")
    def _some_grid(self):
        has_range = self.start is not None and self.stop is not None
        if self.values is not None and not self.values:
            raise ValueError("values is empty: give at least one frequency")
        if not has_range and not self.values:
            raise ValueError("empty frequency grid: give start, stop (and count) or values")
        if has_range and self.stop <= self.start:
            raise ValueError(f"stop ({self.stop}) must be above start ({self.start})")
        if has_range and self.count is None and not self.clustered:
            raise ValueError("a range needs count (or clustered: true)")
        return self

    def declared_points(self) -> int:
        """Points the grid has before clustering (the limit is checked on this and on the final grid)."""
        return (self.count or 0) + len(self.values or [])


class DampingSpec(Strict):
    modal: Optional[float] = Field(None, ge=0, le=MAX_DAMPING, description="constant modal damping ratio zeta")
    table: Optional[list[tuple[Hz, Annotated[float, Field(ge=0, le=MAX_DAMPING)]]]] = Field(
        None, description="[[f_hz, zeta], ...], interpolated")
    per_mode: Optional[list[Annotated[float, Field(ge=0, le=MAX_DAMPING)]]] = Field(
        None, description="zeta of each mode, in mode order")
    structural: Optional[float] = Field(None, ge=0, le=MAX_DAMPING, description="structural (hysteretic) damping g")
    viscous: bool = Field(False, description="use the model's viscous damping matrix (model.damping)")

    @model_validator(mode="after")
    def _one_modal_form(self):
        given = [k for k in ("modal", "table", "per_mode") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give one of modal, table, per_mode; got {given}")
        if self.table is not None and any(z < 0 or f < 0 for f, z in self.table):
            raise ValueError("table: frequencies and damping ratios must be >= 0")
        if self.per_mode is not None and any(z < 0 for z in self.per_mode):
            raise ValueError("per_mode: damping ratios must be >= 0")
        return self


class ExcitationSpec(Strict):
    dof: DofRef
    amplitude: float = Field(1.0, ge=-1e20, le=1e20)
    phase_deg: float = 0.0


class InterfaceForceSpec(Strict):
    """The resultant interface force of a CB substructure, recovered from its CB rows:
    F_b = [M_bb M_bq] xdd + [K_bb K_bq] x (+ the case's reduced K^g rows), resolved into the resultant
    X_b' F_b about ``point`` (component 1..3 force, 4..6 moment)."""

    substructure: str = Field(..., min_length=1, max_length=100)
    component: int = Field(..., ge=1, le=6)
    point: Optional[tuple[float, float, float]] = Field(None, description="moment centre (default: the CB "
                                                        "model's reference point)")


class SubstructureDofSpec(Strict):
    """A physical DOF of a substructure, recovered through its data-recovery matrix when the substructure is
    a CB model reduced in the job (u_o = DTM x, the same rows for accelerations), else read directly."""

    substructure: str = Field(..., min_length=1, max_length=100)
    dof: DofRef


class OutputSpec(Strict):
    name: str = Field(..., min_length=1, max_length=100)
    dof: Optional[DofRef] = Field(None, description="absolute response at this DOF")
    otm: Optional[MatrixRef] = Field(None, description="output transformation matrix (n_out x N) acting on the "
                                     "absolute quantity vector")
    interface_force: Optional[InterfaceForceSpec] = Field(None, description="resultant boundary force of a CB "
                                                          "substructure (substructure jobs)")
    substructure_dof: Optional[SubstructureDofSpec] = Field(None, description="response at a DOF inside a "
                                                            "substructure (substructure jobs)")
    quantity: Literal["displacement", "velocity", "acceleration"] = "acceleration"
    unit: str = Field("", max_length=40)

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in ("dof", "otm", "interface_force", "substructure_dof") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"output {self.name!r}: give exactly one of dof, otm, interface_force or "
                             "substructure_dof")
        return self


class FrfSpec(Strict):
    frequencies: FrequencySpec
    damping: DampingSpec = Field(default_factory=DampingSpec)
    method: Literal["modal", "direct"] = "modal"
    residual_vectors: bool = Field(True, description="modal method: add residual vectors (modal truncation "
                                   "augmentation) for the excitation")
    excitation: list[ExcitationSpec] = Field(..., min_length=1)
    outputs: list[OutputSpec] = Field(..., min_length=1, max_length=200)
    chunks: int = Field(1, ge=1, le=64, description="direct method: split the frequency grid into this many "
                        "chunks, each run as its own worker task and joined into one result")

    @model_validator(mode="after")
    def _unique_outputs(self):
        if self.chunks > 1 and self.method != "direct":
            raise ValueError("chunks > 1 splits a direct solve; the modal method runs in one task")
        names = [o.name for o in self.outputs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"output names must be unique; repeated: {dup}")
        return self


class NotifySpec(Strict):
    """``notify``: when the job ends (succeeded, failed, cancelled) its status record is POSTed to ``url``,
    signed with the principal's webhook secret (README "Webhooks"); the host must be one the operator
    allows (FREEFREE_WEBHOOK_ALLOW), checked at submission."""

    url: str = Field(..., min_length=8, max_length=2000, pattern=r"^https?://")


class _Job(Strict):
    """What every job type has: a name and an optional webhook (``notify``). The fields a type does not take read as None on it (class
    attributes), so code that looks at ``spec.frf`` or ``spec.model`` works on any job."""

    name: str = Field("job", max_length=200)
    notify: Optional[NotifySpec] = None
    refused: ClassVar[tuple[str, ...]] = ()      # fields of the other job types, named in the error
    refusal: ClassVar[str] = ""

    @model_validator(mode="before")
    @classmethod
    def _not_this_type(cls, data: Any) -> Any:
        if isinstance(data, dict):
            extra = [k for k in cls.refused if data.get(k) is not None]
            if extra:
                raise ValueError(cls.refusal.format(extra=extra))
        return data


def _unique(names: list[str], what: str) -> None:
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{what} names must be unique; repeated: {dup}")


class AnalysisJob(_Job):
    """``type: analysis`` (the default): one ``model``, or ``substructures`` assembled into the system; then ERD,
    control, modes and frequency response per case."""

    type: Literal["analysis"] = "analysis"
    model: Optional[ModelSpec] = None
    substructures: Optional[list[SubstructureSpec]] = Field(None, min_length=1, max_length=100)
    erd: Optional[ErdSpec] = None
    control: ControlSpec = Field(default_factory=ControlSpec)
    eigen: EigenSpec = Field(default_factory=EigenSpec)
    cases: Optional[list[CaseSpec]] = Field(None, min_length=1, max_length=100)
    frf: Optional[FrfSpec] = Field(None, description="frequency response of every case")
    case_tasks: int = Field(1, ge=1, le=100, description="on the service: split the cases over this many worker "
                            "tasks, each assembling the system and analysing its share in spec order (after the "
                            "parts' reductions where those run side by side), joined into one result; 1: every "
                            "case in one task")
    liquid: ClassVar[None] = None
    refused = ("liquid",)
    refusal = "'liquid' belongs to a liquid job (type: liquid)"

    @model_validator(mode="after")
    def _parts(self):
        if (self.model is None) == (self.substructures is None):
            raise ValueError("give exactly one of model or substructures")
        if self.substructures:
            _unique([s.name for s in self.substructures], "substructure")
        if self.erd is None:
            raise ValueError("an analysis job needs erd (point, components, cset)")
        for sub in self.substructures or []:
            if sub.erd_stiffness is None:
                continue
            if any(abs(a - b) > 1e-12 * (1 + abs(b)) for a, b in zip(sub.erd_point, self.erd.point)) or \
                    list(sub.erd_components) != list(self.erd.components):
                raise ValueError(f"substructure {sub.name!r}: its erd_stiffness was made for ERD point "
                                 f"{list(sub.erd_point)} and components {sub.erd_components}, the job's erd is "
                                 f"{list(self.erd.point)} / {self.erd.components}")
        return self

    @model_validator(mode="after")
    def _frf_outputs(self):
        if self.frf is None:
            return self
        if not self.frf.damping.viscous:
            damped = [s.name for s in self.substructures or []
                      if s.damping is not None or (s.reduce is not None and (s.reduce.damping is not None
                                                                             or s.reduce.damping_table is not None))]
            if damped:
                raise ValueError(f"substructures {damped} bring their own damping, which the frequency response "
                                 "uses only with frf.damping.viscous: true (it then adds to frf.damping's modal or "
                                 "structural damping); set it, or drop the substructures' damping")
        subs = {s.name: s for s in self.substructures or []}
        for o in self.frf.outputs:
            if o.substructure_dof is not None and o.substructure_dof.substructure not in subs:
                raise ValueError(f"frf.outputs[{o.name}].substructure_dof: no substructure named "
                                 f"{o.substructure_dof.substructure!r} (have {sorted(subs)})")
            if o.interface_force is None:
                continue
            sub = subs.get(o.interface_force.substructure)
            if sub is None:
                raise ValueError(f"frf.outputs[{o.name}].interface_force: no substructure named "
                                 f"{o.interface_force.substructure!r} (have {sorted(subs)})")
            if sub.form != "cb" and sub.reduce is None:
                raise ValueError(f"frf.outputs[{o.name}].interface_force: substructure {sub.name!r} is not a "
                                 "CB model (give it a reduce block or form 'cb')")
        return self

    @model_validator(mode="after")
    def _unique_case_names(self):
        if self.cases:
            _unique([c.name for c in self.cases], "case")
        return self

    @model_validator(mode="after")
    def _case_tasks(self):
        if self.case_tasks == 1:
            return self
        n = len(self.cases or ())
        if self.case_tasks > max(n, 1):
            raise ValueError(f"case_tasks = {self.case_tasks} is more than the job's {n or 1} case"
                             f"{'s' if n > 1 else ''}; give at most one task per case")
        if self.frf is not None and self.frf.chunks > 1:
            raise ValueError("case_tasks and frf.chunks both split the job over worker tasks; give one of them")
        return self

    def references(self) -> dict[str, MatrixRef]:
        """Every input reference, keyed by where it sits in the spec (model.mass, frf.outputs[f].otm, ...)."""
        if self.model is not None:
            refs = {f"model.{k}": v for k, v in self.model.references().items()}
        else:
            refs = {f"substructures[{s.name}].{k}": v for s in self.substructures for k, v in s.references().items()}
        if self.frf is not None:
            refs.update({f"frf.outputs[{o.name}].otm": o.otm for o in self.frf.outputs if o.otm is not None})
        return refs

    def resolved_cases(self) -> list[CaseSpec]:
        """The cases; without ``cases``, one case "default" with every supplied K^g (and K^cor) and the
        top-level control setting."""
        if self.cases:
            return [c.model_copy(update={"control": self.control.enabled if c.control is None else c.control})
                    for c in self.cases]
        if self.model is not None:
            prestress = list(self.model.geometric_stiffness)
            if self.model.follower_correction is not None:
                prestress.append("follower_correction")
        else:
            prestress = sorted({k for s in self.substructures for k in s.geometric_stiffness})
            if any(s.follower_correction is not None for s in self.substructures):
                prestress.append("follower_correction")
        return [CaseSpec(name="default", prestress=prestress, control=self.control.enabled)]


class ReduceJob(_Job):
    """``type: reduce``: one substructure with a ``reduce`` block, reduced to a CB model, checked and stored as
    new matrices that later jobs reference with ``"form": "cb"``."""

    type: Literal["reduce"]
    substructures: list[SubstructureSpec] = Field(..., min_length=1, max_length=1)
    eigen: EigenSpec = Field(default_factory=EigenSpec, description="its backend factorizes the reduction")
    model: ClassVar[None] = None
    erd: ClassVar[None] = None
    frf: ClassVar[None] = None
    cases: ClassVar[None] = None
    liquid: ClassVar[None] = None
    refused = ("erd", "frf", "cases", "model", "liquid")
    refusal = "a reduce job only reduces and checks one substructure; drop {extra}"

    @model_validator(mode="after")
    def _one_reduction(self):
        if self.substructures[0].reduce is None:
            raise ValueError("a reduce job takes exactly one substructure with a 'reduce' block")
        return self

    def references(self) -> dict[str, MatrixRef]:
        s = self.substructures[0]
        return {f"substructures[{s.name}].{k}": v for k, v in s.references().items()}


class LiquidJob(_Job):
    """``type: liquid``: the fluid builder: the mass and stiffness of the liquid in a tank, stored as new
    matrices with their DOF table and a ready ``substructures`` entry for a later job."""

    type: Literal["liquid"]
    liquid: LiquidSpec = Field(..., description="the liquid job's tank")
    model: ClassVar[None] = None
    substructures: ClassVar[None] = None
    erd: ClassVar[None] = None
    frf: ClassVar[None] = None
    cases: ClassVar[None] = None
    refused = ("model", "substructures", "erd", "frf", "cases")
    refusal = "a liquid job takes 'liquid' (the tank) only; drop {extra}"

    def references(self) -> dict[str, MatrixRef]:
        on = self.liquid.on_beam or self.liquid.on_wall_mesh
        return {} if on is None else \
            {f"liquid.{'on_beam' if self.liquid.on_beam else 'on_wall_mesh'}.dof_table": on.dof_table}


JOB_TYPES = {"analysis": AnalysisJob, "reduce": ReduceJob, "liquid": LiquidJob}


def _job_type(value: Any) -> Any:
    """The discriminator: ``type``, "analysis" when absent."""
    found = value.get("type", "analysis") if isinstance(value, dict) else getattr(value, "type", None)
    return found if isinstance(found, str) else None


JobSpec = Annotated[Union[Annotated[AnalysisJob, Tag("analysis")], Annotated[ReduceJob, Tag("reduce")],
                          Annotated[LiquidJob, Tag("liquid")]],
                    Discriminator(_job_type, custom_error_type="invalid_job_type",
                                  custom_error_message="type must be one of 'analysis', 'reduce', 'liquid'")]
"""A job spec: one of the three job types, told apart by ``type`` (default "analysis")."""

_ADAPTER: TypeAdapter = TypeAdapter(JobSpec)


def parse_spec(data: Any) -> AnalysisJob | ReduceJob | LiquidJob:
    """The job spec of a JSON-like object (raises pydantic's ValidationError)."""
    return _ADAPTER.validate_python(data)


def spec_sha256(spec: AnalysisJob | ReduceJob | LiquidJob) -> str:
    """sha256 of the spec's canonical JSON (every field, defaults included, keys sorted): what an
    Idempotency-Key is bound to."""
    return hashlib.sha256(json.dumps(spec.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()


def parse_spec_json(text: str | bytes) -> AnalysisJob | ReduceJob | LiquidJob:
    """The job spec of a JSON document (raises pydantic's ValidationError)."""
    return _ADAPTER.validate_json(text)
