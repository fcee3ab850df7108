"""The parts of a job spec's model: matrix references, a model's and a substructure's matrices, the
Craig-Bampton reduction of a substructure, and the liquid builder's tank (JSON contract, extend, do not
break; :mod:`schemas.spec` holds the jobs that use them)."""
from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from freefree.dofsets import MAX_GRID_ID

GridId = Annotated[int, Field(ge=1, le=MAX_GRID_ID)]
# the largest frequency a spec may name, Hz: a structure's dynamics end far below it, and its circular
# frequency squared (and a response scaled by it) stays far from overflow
MAX_HZ = 1e6
Hz = Annotated[float, Field(ge=0, le=MAX_HZ)]
# a tank's sizes in metres (a tank's density and gravity have their bounds at their fields)
Length = Annotated[float, Field(ge=1e-4, le=1e4)]
# a coordinate of a point in the basic frame, metres
Coordinate = Annotated[float, Field(ge=-1e6, le=1e6)]
Point = tuple[Coordinate, Coordinate, Coordinate]
DofRef = tuple[GridId, Annotated[int, Field(ge=0, le=6)]]


class Strict(BaseModel):
    """Every spec model: unknown fields are refused, and so are non-finite numbers (NaN, Infinity, and
    1e400, which JSON parsing turns into Infinity) in any float field, at the field that holds them."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class MatrixRef(Strict):
    path: Optional[str] = Field(None, description="local file (CLI only), relative to the spec's folder")
    id: Optional[str] = Field(None, max_length=200, description="id of an uploaded matrix (service)")
    name: Optional[str] = Field(None, description="matrix name inside a multi-matrix file (OP4)")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.path is None) == (self.id is None):
            raise ValueError("a matrix reference needs exactly one of 'path' or 'id'")
        return self


def split_reference_key(key: str) -> tuple[str, str]:
    """A key of :meth:`JobSpec.references` split into its part and the field in it: "model.mass" ->
    ("model", "mass"); "substructures[ring].geometric_stiffness.dead" -> ("substructures[ring]",
    "geometric_stiffness.dead"); "frf.outputs[x].otm" -> ("frf", "outputs[x].otm")."""
    if key.startswith("substructures["):
        head, _, rest = key.partition("].")
        return head + "]", rest
    head, _, rest = key.partition(".")
    return head, rest


def part_references(part, optional: tuple[str, ...]) -> dict[str, MatrixRef]:
    """The matrix references of a model or substructure, keyed by field (geometric_stiffness.<name>)."""
    refs = {"dof_table": part.dof_table, "mass": part.mass, "stiffness": part.stiffness}
    refs.update({f"geometric_stiffness.{k}": v for k, v in part.geometric_stiffness.items()})
    refs.update({key: getattr(part, key) for key in optional if getattr(part, key) is not None})
    return refs


class PartMatrices(Strict):
    """The matrices of every model part: DOF table, mass, stiffness, K^g per prestress name and K^cor."""

    dof_table: MatrixRef
    mass: MatrixRef
    stiffness: MatrixRef
    geometric_stiffness: dict[str, MatrixRef] = Field(
        default_factory=dict, description="K^g per prestress name, e.g. {'dead': ..., 'follower': ...}; "
        "substructures' are assembled by name")
    follower_correction: Optional[MatrixRef] = Field(None, description="K^cor (prestress name "
                                                     "'follower_correction'); may be nonsymmetric")

    @field_validator("geometric_stiffness")
    @classmethod
    def _names(cls, v):
        for key in v:
            if key == "follower_correction" or not key.replace("_", "").isalnum():
                raise ValueError(f"geometric_stiffness name {key!r}: use a short name such as 'dead' "
                                 "or 'follower' ('follower_correction' is reserved for K^cor)")
        return v


class ModelSpec(PartMatrices):
    erd_mass: Optional[MatrixRef] = Field(None, description="(R+N)-square ERD-form mass addition")
    drawing: Optional[MatrixRef] = Field(None, description="element connectivity to draw the model with (CSV "
                                         "g1,g2,g3,g4: lines, triangles, quads); for viewers only")
    erd_stiffness: Optional[MatrixRef] = Field(None, description="(R+N)-square ERD-form stiffness addition")
    damping: Optional[MatrixRef] = Field(None, description="viscous damping matrix in absolute coordinates, "
                                         "used by frf.damping.viscous")
    fluid_set: Optional[list[DofRef]] = Field(None, description="the f-set: fluid DOF for mode typing")

    def references(self) -> dict[str, MatrixRef]:
        return part_references(self, ("follower_correction", "erd_mass", "erd_stiffness", "damping", "drawing"))


class ReduceSpec(Strict):
    """Craig-Bampton reduction of a substructure (freefree.cb.craig_bampton)."""

    boundary: list[DofRef] = Field(..., min_length=1, description="the b-set (interface DOF)")
    n_modes: Optional[int] = Field(None, ge=0, le=5000, description="fixed-interface modes kept")
    cutoff_hz: Optional[float] = Field(None, gt=0, le=MAX_HZ, description="keep fixed-interface modes up to this "
                                       "frequency (with n_modes: both limits)")
    residual_dofs: list[DofRef] = Field(default_factory=list, description="interior load DOF: one residual "
                                        "vector (modal truncation augmentation) each")
    damping: Optional[Union[float, list[float]]] = Field(
        None, description="modal damping ratio of the kept modes: one number, or one per kept mode in order "
        "(residual vectors get the first one's value when one number is given, else 0)")
    damping_table: Optional[list[tuple[float, float]]] = Field(
        None, description="frequency-dependent modal damping: [[f_hz, zeta], ...], interpolated linearly at each "
        "kept mode's (and residual vector's) fixed-interface frequency, constant beyond the ends")
    output_dofs: Optional[list[DofRef]] = Field(None, description="rows of the displacement/acceleration "
                                                "recovery matrix (default: every interior DOF)")
    reference_point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _some_limit(self):
        z = self.damping if isinstance(self.damping, list) else [self.damping or 0.0]
        if any(not (v >= 0) for v in z):
            raise ValueError(f"reduce.damping: damping ratios must be >= 0, got {self.damping}")
        if self.damping_table is not None:
            if self.damping is not None:
                raise ValueError("reduce: give damping or damping_table, not both")
            t = self.damping_table
            if not t or any(not (0 <= zeta < float("inf")) or not (0 <= f < float("inf")) for f, zeta in t):
                raise ValueError(f"reduce.damping_table: rows [f_hz >= 0, zeta >= 0] expected, got {t}")
            if any(b[0] <= a[0] for a, b in zip(t, t[1:])):
                raise ValueError("reduce.damping_table: frequencies must be strictly increasing")
        if self.n_modes is None and self.cutoff_hz is None:
            raise ValueError("reduce: give n_modes and/or cutoff_hz (how many fixed-interface modes to keep)")
        return self


class SubstructureSpec(PartMatrices):
    """One substructure of an assembled system: a full model in absolute coordinates (``form`` "full",
    optionally reduced in the job by ``reduce``) or a Craig-Bampton model (``form`` "cb": the DOF table lists
    the ``n_boundary`` boundary DOF first, then one scalar point (component 0) per modal coordinate)."""

    name: str = Field(..., min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.+ -]+$")
    form: Literal["full", "cb"] = "full"
    damping: Optional[MatrixRef] = Field(None, description="viscous damping matrix (absolute, or CB form)")
    fluid_set: Optional[list[DofRef]] = Field(None, description="f-set of a full substructure, reduced in the job "
                                              "or not (mode typing)")
    n_boundary: Optional[int] = Field(None, ge=1, description="form cb: boundary DOF (the first rows)")
    reduce: Optional[ReduceSpec] = Field(None, description="form full: reduce to a CB model in the job")
    dtm: Optional[MatrixRef] = Field(None, description="form cb: the data-recovery matrix u_o = DTM x of a "
                                     "reduce job (n_out x (boundary + modal)), for substructure_dof outputs")
    dtm_dofs: Optional[MatrixRef] = Field(None, description="form cb: the DOF table of the DTM's rows")
    drawing: Optional[MatrixRef] = Field(None, description="element connectivity to draw the part with (CSV "
                                         "g1,g2,g3,g4); for viewers only")
    fluid_block: Optional[MatrixRef] = Field(None, description="form cb: T' M_f T, the fluid-set block of the "
                                             "mass in CB coordinates (a reduce job of a part with a fluid_set "
                                             "writes it), for mode typing; with structure_block")
    structure_block: Optional[MatrixRef] = Field(None, description="form cb: T' M_s T, the structure block")
    modal_rigid: Optional[MatrixRef] = Field(None, description="form cb: X_q (n_q x 6), the modal coordinates' "
                                             "rigid-body rows about the origin, for a part whose constraint modes "
                                             "do not carry its rigid motions (a liquid; a reduce job writes it)")
    erd_stiffness: Optional[MatrixRef] = Field(None, description="(R + n)-square ERD-form stiffness addition in "
                                               "this substructure's DOF order (a liquid job's output; reduced with "
                                               "the part when it has 'reduce'), or in its CB coordinates for form "
                                               "'cb' (a reduce job's output), valid for erd_point and "
                                               "erd_components")
    erd_point: Optional[tuple[float, float, float]] = None
    erd_components: Optional[list[int]] = None

    @model_validator(mode="after")
    def _form(self):
        if self.form == "cb":
            if self.n_boundary is None:
                raise ValueError(f"substructure {self.name!r}: form 'cb' needs n_boundary (the boundary DOF "
                                 "that come first in its matrices)")
            if self.reduce is not None:
                raise ValueError(f"substructure {self.name!r}: a CB model is reduced already; drop 'reduce'")
        elif self.n_boundary is not None:
            raise ValueError(f"substructure {self.name!r}: n_boundary belongs to form 'cb'")
        if (self.dtm is None) != (self.dtm_dofs is None) or (self.dtm is not None and self.form != "cb"):
            raise ValueError(f"substructure {self.name!r}: dtm and dtm_dofs come together, with form 'cb'")
        if (self.fluid_block is None) != (self.structure_block is None) or \
                (self.fluid_block is not None and self.form != "cb"):
            raise ValueError(f"substructure {self.name!r}: fluid_block and structure_block come together, with "
                             "form 'cb' (a reduction in the job makes its own from the fluid_set)")
        if self.modal_rigid is not None and self.form != "cb":
            raise ValueError(f"substructure {self.name!r}: modal_rigid belongs to form 'cb' (a reduction in the "
                             "job computes its own)")
        if self.erd_stiffness is not None and (self.erd_point is None or self.erd_components is None):
            raise ValueError(f"substructure {self.name!r}: erd_stiffness needs the erd_point and erd_components "
                             "it was made for")
        if self.fluid_set and self.form == "cb":
            raise ValueError(f"substructure {self.name!r}: a fluid_set needs the physical fluid DOF, which an "
                             "uploaded CB model does not have; upload the full part with 'reduce' (the job "
                             "then carries its fluid set through the reduction)")
        return self

    def references(self) -> dict[str, MatrixRef]:
        return part_references(self, ("drawing", "follower_correction", "damping", "erd_stiffness", "dtm", "dtm_dofs",
                                      "modal_rigid", "fluid_block", "structure_block"))


class OnGridSpec(Strict):
    """Coupling (1): a rigid tank riding on one structural grid (its 6 DOF are the w set)."""

    grid: GridId
    position: Point = Field(..., description="where the grid is (basic)")


class OnBeamSpec(Strict):
    """Coupling (2): the tank's wall moves with the cross-sections of a beam along z."""

    dof_table: MatrixRef = Field(..., description="the beam's DOF table (consecutive nodes are its elements)")
    z_bottom: Coordinate = Field(..., description="height of the tank's flat bottom")
    axis_xy: Optional[tuple[Coordinate, Coordinate]] = Field(None, description="tank axis (default: the beam axis)")


class OnWallMeshSpec(Strict):
    """Coupling (3): the liquid's wall nodes are grids of the structure's wall mesh."""

    dof_table: MatrixRef = Field(..., description="the wall mesh's DOF table (grids at the liquid's wall nodes, "
                                 "freefree.fluids.liquid_wall_points)")


class LiquidSpec(Strict):
    """An incompressible, inviscid liquid with a free surface in a closed tank, gravity along -z
    (freefree.fluids)."""

    shape: Literal["box", "cylinder"]
    dims: list[Length] = Field(..., min_length=2, max_length=3, description="box: [a, b, height]; cylinder: "
                               "[radius, height]; metres, 1e-4 to 1e4")
    fill_height: Length
    density: float = Field(..., gt=0, le=1e5, description="rho, kg/m^3")
    gravity: float = Field(..., gt=0, le=1e4, description="apparent acceleration a = thrust/mass, m/s^2")
    position: Optional[Point] = Field(None, description="the tank's bottom centre; on_grid: "
                                                           "default the grid, on_wall_mesh: default the origin "
                                                           "(on_beam places it by z_bottom and axis_xy)")
    mesh: Optional[int] = Field(None, ge=2, le=40, description="elements across (default: 1 % on the first "
                                "sloshing modes)")
    first_grid: GridId = Field(1001, description="first free-surface grid id")
    on_grid: Optional[OnGridSpec] = None
    on_beam: Optional[OnBeamSpec] = None
    on_wall_mesh: Optional[OnWallMeshSpec] = None
    erd_point: Optional[Point] = Field(
        None, description="ERD point of the analyses that will use the liquid: with it the job also delivers the "
        "ERD-form stiffness (K_rr about that point; for a wall mesh also the rotation-wall coupling); required "
        "for on_wall_mesh")
    erd_components: list[int] = Field(default_factory=lambda: [1, 2, 3, 4, 5, 6], min_length=1, max_length=6)

    @model_validator(mode="after")
    def _geometry(self):
        given = [k for k in ("on_grid", "on_beam", "on_wall_mesh") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("liquid: give exactly one coupling, on_grid, on_beam or on_wall_mesh")
        if self.on_wall_mesh is not None and self.erd_point is None:
            raise ValueError("liquid.on_wall_mesh needs erd_point: a wall mesh's liquid comes with an ERD-form "
                             "stiffness about the analysis' ERD point")
        want = 3 if self.shape == "box" else 2
        if len(self.dims) != want:
            raise ValueError(f"liquid.dims: a {self.shape} needs "
                             f"{'[a, b, height]' if want == 3 else '[radius, height]'}, got {self.dims}")
        if any(not d > 0 for d in self.dims):
            raise ValueError(f"liquid.dims must be positive, got {self.dims}")
        if self.fill_height > self.dims[-1]:
            raise ValueError(f"liquid.fill_height {self.fill_height} is above the tank (height {self.dims[-1]})")
        if self.on_beam is not None and self.position is not None:
            raise ValueError("liquid.position belongs to on_grid and on_wall_mesh; a tank on a beam is placed by "
                             "on_beam.z_bottom and axis_xy")
        if len(set(self.erd_components)) != len(self.erd_components) or \
                any(c < 1 or c > 6 for c in self.erd_components):
            raise ValueError(f"liquid.erd_components: expected distinct components in 1..6, got {self.erd_components}")
        return self
