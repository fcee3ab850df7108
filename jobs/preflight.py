"""Pre-flight validation of a job spec against its inputs, before any worker runs it (the API at
submission, 422 at once; ``freefree run`` before it starts).

The referenced inputs exist, are of the right kind (matrix or CSV DOF table) and agree in size with their
part's DOF table; every DOF the spec names is in the DOF table of its part (or, for a substructure job, is
a DOF the assembled system will have); the FRF grid is within the configured number of points. Inputs are
described by a :class:`Catalog`: the owner's stored matrices (:class:`StoreCatalog`) or files beside the
spec (:class:`LocalCatalog`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Protocol

from freefree.checks import INPUT_SYMMETRY_TOL, MUST_BE_SYMMETRIC, is_follower
from freefree.dofsets import DofTable, describe_dof
from freefree.errors import InputError
from freefree.fluids.liquid import DEFAULT_MESH, condensation_work, limits_text
from freefree.formats.drawing import read_drawing
from jobs.access import owned_matrix
from jobs.store import Store
from schemas.parts import MatrixRef, split_reference_key
from schemas.spec import JobSpec


KIND_NAMES = {"matrix": "matrix", "dof_table": "DOF table", "drawing": "drawing"}


class PreflightError(InputError):
    """The spec does not fit its inputs; ``code`` names the kind (the API's error code, HTTP 422)."""

    def __init__(self, message: str, code: str = "invalid_input"):
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class InputInfo:
    """What pre-flight needs to know of one referenced input."""
    kind: str                               # "matrix" | "dof_table" | "drawing"
    shape: tuple[int, int] = (0, 0)         # a matrix's
    n_dof: int = 0                          # a DOF table's rows
    names: tuple[str, ...] = ()             # the names it answers to (an OP4 matrix: its name)
    asymmetry: Optional[float] = None       # a square matrix's max |A - A'| / max |A| (None: not known)


class Catalog(Protocol):
    def info(self, where: str, ref: MatrixRef) -> InputInfo: ...

    def dof_table(self, where: str, ref: MatrixRef) -> DofTable: ...


class StoreCatalog:
    """The owner's stored matrices, by id (the metadata recorded at upload: nothing is loaded but the small
    CSV DOF tables)."""

    def __init__(self, store: Store, owner: str):
        self.store, self.owner = store, owner

    def _meta(self, where: str, ref: MatrixRef) -> dict:
        if ref.path is not None:
            raise PreflightError(f"{where}: the service takes uploaded matrices by id ({{\"id\": ...}}); upload "
                                 f"{ref.path!r} with POST /v1/matrices first", "path_reference")
        meta = owned_matrix(self.store, ref.id, self.owner)
        if meta is None:
            raise PreflightError(f"{where}: no uploaded matrix with id {ref.id!r}", "unknown_matrix")
        return meta

    def info(self, where: str, ref: MatrixRef) -> InputInfo:
        meta = self._meta(where, ref)
        names = tuple(str(n) for n in (meta.get("name"), meta.get("op4_name")) if n)
        if meta.get("kind") == "dof_table":
            return InputInfo("dof_table", n_dof=int(meta["n_dof"]), names=names)
        if meta.get("kind") == "drawing":
            return InputInfo("drawing", names=names)
        return InputInfo("matrix", shape=tuple(meta["shape"]), names=names, asymmetry=meta.get("asymmetry"))

    def dof_table(self, where: str, ref: MatrixRef) -> DofTable:
        text = self.store.matrix_path(self._meta(where, ref)).read_bytes().decode("utf-8-sig", errors="replace")
        return DofTable.from_csv_text(text, source=where)


class LocalCatalog:
    """Files named by path, relative to the spec's folder (the CLI); each is read once."""

    def __init__(self, base_dir: Path):
        self.base_dir = Path(base_dir)
        self._seen: dict[tuple[str, Optional[str]], InputInfo] = {}

    def _path(self, where: str, ref: MatrixRef) -> Path:
        if ref.path is None:
            raise PreflightError(f"{where}: a matrix id ({ref.id!r}) can only be resolved by the service; the CLI "
                                 "needs {\"path\": ...}", "id_reference")
        p = Path(ref.path)
        return p if p.is_absolute() else self.base_dir / p

    def info(self, where: str, ref: MatrixRef) -> InputInfo:
        key = (str(self._path(where, ref)), ref.name)
        if key not in self._seen:
            if where.endswith((".dof_table", ".dtm_dofs")):
                self._seen[key] = InputInfo("dof_table", n_dof=self.dof_table(where, ref).size)
            elif where.endswith(".drawing"):
                read_drawing(self._path(where, ref), label=f"{where} ({ref.path})")
                self._seen[key] = InputInfo("drawing")
            else:
                from freefree.formats.matrices import read_matrix      # the CLI's side: the API never loads one
                A = read_matrix(self._path(where, ref), label=f"{where} ({ref.path})", name=ref.name)
                self._seen[key] = InputInfo("matrix", shape=tuple(int(s) for s in A.shape),
                                            names=(ref.name,) if ref.name else ())
        return self._seen[key]

    def dof_table(self, where: str, ref: MatrixRef) -> DofTable:
        from freefree.formats.matrices import read_dof_table
        return read_dof_table(self._path(where, ref), label=f"{where} ({ref.path})")


def check_liquid_mesh(spec: JobSpec) -> None:
    """A liquid job whose mesh would be too large or too slow to condense
    (:attr:`freefree.fluids.liquid.CondensationWork.too_large`, a wall mesh's wall columns counted) is
    refused, naming the finest mesh within the limits. A beam tank's wall columns (6 per beam node in the
    tank) are known only once its beam is read: the builder counts them before it makes the wall fluxes, and
    such a job fails then (invalid_input) rather than at submission."""
    q = spec.liquid

    def work(n: int | None):
        rigid = condensation_work(q.shape, q.dims, q.fill_height, n)
        return rigid if q.on_wall_mesh is None else \
            condensation_work(q.shape, q.dims, q.fill_height, n, n_wall=3 * rigid.wall_nodes)
    given = work(q.mesh)
    if not given.too_large:
        return
    n = q.mesh or DEFAULT_MESH[q.shape]
    while n > 2 and work(n).too_large:
        n -= 1
    hint = f"use mesh {n} or coarser" if not work(n).too_large else \
        "even mesh 2 is too large: the tank's proportions ask for too many elements"
    raise PreflightError(f"liquid.mesh: {q.mesh if q.mesh is not None else 'the default'} gives "
                         f"{given.describe()}, more than a liquid may take ({limits_text()}); {hint}")


def check_spec(spec: JobSpec, catalog: Catalog, max_frequencies: int) -> None:
    """Raise :class:`PreflightError` (or :class:`InputError`) naming the first thing the spec gets wrong
    about its inputs; see the module docstring."""
    if spec.type == "liquid":
        check_liquid_mesh(spec)
    if spec.frf is not None and spec.frf.frequencies.declared_points() > max_frequencies:
        raise PreflightError(f"frf.frequencies: {spec.frf.frequencies.declared_points()} points is more than the "
                             f"configured limit of {max_frequencies} (FREEFREE_MAX_FREQUENCIES)")
    n_dof: dict[str, int] = {}
    shapes: dict[str, tuple[int, int]] = {}
    for where, ref in spec.references().items():
        info = catalog.info(where, ref)
        if ref.name is not None and info.names and ref.name.lower() not in [n.lower() for n in info.names]:
            raise PreflightError(f"{where}: matrix {ref.id!r} is named {info.names[0]!r}, not {ref.name!r} (each "
                                 "matrix of an OP4 file has its own id)")
        if where.endswith(".drawing"):
            if info.kind != "drawing":
                raise PreflightError(f"{where}: {ref.id or ref.path!r} is a {KIND_NAMES[info.kind]}, not a "
                                     "CSV drawing (g1,g2,g3,g4)")
            continue
        if where.endswith((".dof_table", ".dtm_dofs")):
            if info.kind != "dof_table":
                raise PreflightError(f"{where}: {ref.id or ref.path!r} is a {KIND_NAMES[info.kind]}, not a CSV "
                                     "DOF table")
            if where.endswith(".dof_table"):
                n_dof[split_reference_key(where)[0]] = info.n_dof
        else:
            if info.kind != "matrix":
                raise PreflightError(f"{where}: {ref.id or ref.path!r} is a {KIND_NAMES[info.kind]}, not a matrix")
            shapes[where] = info.shape
    check_dofs(spec, catalog)
    _check_shapes(shapes, n_dof)
    _check_symmetry(spec, catalog)


def _check_symmetry(spec: JobSpec, catalog: Catalog) -> None:
    """K, M, the damping and every K^g but a follower's are symmetric within INPUT_SYMMETRY_TOL (the
    asymmetry measured at upload; the core checks the same when it loads them)."""
    for where, ref in spec.references().items():
        part, key = split_reference_key(where)
        if part == "frf" or not (key in ("stiffness", "mass", "damping") or
                                 (key.startswith("geometric_stiffness.") and
                                  not is_follower(key[len("geometric_stiffness."):]))):
            continue
        a = catalog.info(where, ref).asymmetry
        if a is not None and a > INPUT_SYMMETRY_TOL:
            raise PreflightError(f"{where}: not symmetric (max |A - A'| / max |A| = {a:.2e}, more than "
                                 f"{INPUT_SYMMETRY_TOL:g}); {MUST_BE_SYMMETRIC}", "not_symmetric")


def _check_shapes(shapes: dict[str, tuple[int, int]], n_dof: dict[str, int]) -> None:
    """Square matrices of their part's DOF count; an OTM with one column per DOF of the model."""
    system_n = n_dof.get("model")                        # substructures: known only once assembled
    for where, (rows, cols) in shapes.items():
        part, key = split_reference_key(where)
        if part == "frf":                                # an OTM: n_out x N
            if system_n is not None and cols != system_n:
                raise PreflightError(f"{where}: {rows} x {cols} has {cols} columns; an output transformation "
                                     f"matrix needs one per DOF ({system_n})")
            continue
        if rows != cols and key not in ("dtm", "modal_rigid"):
            raise PreflightError(f"{where}: expected a square matrix, got {rows} x {cols}")
        if key == "modal_rigid" and cols != 6:
            raise PreflightError(f"{where}: {rows} x {cols}, expected one row per modal coordinate and 6 columns "
                                 "(the rigid-body motions about the origin)")
        if key in ("erd_mass", "erd_stiffness", "dtm", "modal_rigid"):   # (R+N) square; n_out x n; n_q x 6
            continue
        if part in n_dof and rows != n_dof[part]:
            raise PreflightError(f"{where}: {rows} x {cols} does not match the {part} DOF table's {n_dof[part]} DOF")


def spec_dof_sets(spec: JobSpec) -> dict[str, dict[str, list]]:
    """Every DOF set the spec names, by the part whose DOF table must hold it ("model", "substructures[a]",
    or "system": any substructure's table) and where it sits in the spec."""
    system = "model" if spec.model is not None else "system"
    sets: dict[str, dict[str, list]] = {system: {}}
    if spec.erd is not None:
        sets[system]["erd.cset"] = [tuple(d) for d in spec.erd.cset]
    sets[system]["eigen.shape_dofs"] = [tuple(d) for d in spec.eigen.shape_dofs]
    if spec.model is not None and spec.model.fluid_set:
        sets["model"]["model.fluid_set"] = [tuple(d) for d in spec.model.fluid_set]
    for sub in spec.substructures or []:
        part = sets.setdefault(f"substructures[{sub.name}]", {})
        if sub.fluid_set:
            part[f"substructures[{sub.name}].fluid_set"] = [tuple(d) for d in sub.fluid_set]
        if sub.reduce is not None:
            part[f"substructures[{sub.name}].reduce.boundary"] = [tuple(d) for d in sub.reduce.boundary]
            part[f"substructures[{sub.name}].reduce.residual_dofs"] = [tuple(d) for d in sub.reduce.residual_dofs]
            if sub.reduce.output_dofs is not None:
                part[f"substructures[{sub.name}].reduce.output_dofs"] = [tuple(d) for d in sub.reduce.output_dofs]
    if spec.frf is not None:
        for i, e in enumerate(spec.frf.excitation):
            sets[system][f"frf.excitation[{i}].dof"] = [tuple(e.dof)]
        for o in spec.frf.outputs:
            if o.dof is not None:
                sets[system][f"frf.outputs[{o.name}].dof"] = [tuple(o.dof)]
    return sets


def _boundary_of(sub, table: DofTable) -> set[tuple[int, int]]:
    """The DOF a substructure brings to the system: all of a full one, the boundary of one reduced in the
    job, the first n_boundary rows of an uploaded CB model."""
    if sub.reduce is not None:
        return {(int(g), int(c)) for g, c in sub.reduce.boundary}
    rows = range(table.size) if sub.form == "full" else range(min(int(sub.n_boundary), table.size))
    return {(int(table.grid[r]), int(table.component[r])) for r in rows}


def _system_dofs(spec: JobSpec, tables: dict[str, DofTable]) -> set[tuple[int, int]]:
    """The physical DOF the assembled system will have (:func:`_boundary_of` over the substructures)."""
    known: set[tuple[int, int]] = set()
    for sub in spec.substructures:
        known |= _boundary_of(sub, tables[f"substructures[{sub.name}]"])
    return known


def _check_substructure_dofs(spec: JobSpec, catalog: Catalog, tables: dict[str, DofTable]) -> None:
    """A substructure_dof output names a DOF its substructure can recover: any DOF of a full one; of one
    reduced in the job, a boundary DOF or one of its output DOF (default: every DOF); of an uploaded CB model,
    a boundary DOF or a row of its dtm_dofs."""
    subs = {s.name: s for s in spec.substructures or []}
    for o in (spec.frf.outputs if spec.frf is not None else []):
        if o.substructure_dof is None:
            continue
        sub, dof = subs[o.substructure_dof.substructure], tuple(map(int, o.substructure_dof.dof))
        where = f"frf.outputs[{o.name}].substructure_dof"
        table = tables[f"substructures[{sub.name}]"]
        if sub.form == "full" and (sub.reduce is None or sub.reduce.output_dofs is None):
            table.indices([dof], what=where)
            continue
        recoverable = _boundary_of(sub, table)
        if sub.reduce is not None:
            recoverable |= {(int(g), int(c)) for g, c in sub.reduce.output_dofs}
        elif sub.dtm_dofs is not None:
            dt = catalog.dof_table(f"substructures[{sub.name}].dtm_dofs", sub.dtm_dofs)
            recoverable |= {(int(g), int(c)) for g, c in zip(dt.grid, dt.component)}
        if dof not in recoverable:
            raise InputError(f"{where}: {describe_dof(*dof)} cannot be recovered from substructure {sub.name!r} "
                             "(not a boundary DOF, nor a row of its data-recovery matrix)")


def check_dofs(spec: JobSpec, catalog: Catalog) -> None:
    """The DOF the spec names exist in the DOF tables (CSV: read here, they are small); a system DOF of a
    substructure job must be one the assembled system will have. (A liquid job names none.)"""
    if spec.type == "liquid":
        return
    tables = {"model": catalog.dof_table("model.dof_table", spec.model.dof_table)} if spec.model is not None \
        else {f"substructures[{s.name}]": catalog.dof_table(f"substructures[{s.name}].dof_table", s.dof_table)
              for s in spec.substructures}
    known = _system_dofs(spec, tables) if spec.substructures else set()
    for part, named in spec_dof_sets(spec).items():
        for where, entries in named.items():
            if part != "system":
                tables[part].indices(entries, what=where)
                continue
            missing = [d for d in entries if (int(d[0]), int(d[1])) not in known]
            if missing:
                raise InputError(f"{where}: DOF (grid {missing[0][0]}, component {missing[0][1]}) is not a DOF of "
                                 "the assembled system (not in a full substructure, nor on the boundary of a "
                                 "reduced or CB one)")
    _check_substructure_dofs(spec, catalog, tables)
