"""The job spec translated into the core's typed settings: the one place where the spec meets freefree.

:func:`load_model` builds the analysis model (one model, or the assembled substructures) from the loaded
inputs; :func:`erd_settings`, :func:`eigen_settings`, :func:`case_specs` and :func:`frf_settings` give the
settings of :mod:`freefree.analysis`; :func:`substructure_input` those of :mod:`freefree.substructures`.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Callable, Mapping, Optional

from freefree import analysis
from freefree.formats.drawing import Drawing
from freefree.substructures import (ReducedElsewhere, ReducedPart, ReduceSettings, SubstructureInput,
                                    assemble_system, interface_force_otm, reduce_part, substructure_dof_otm)
from jobs.inputs import Resolver, load_inputs
from schemas.parts import split_reference_key
from schemas.spec import JobSpec

# how a job gets the reduction of one of its parts: (its reduction key, a thunk that reads the part's inputs
# and reduces it) -> (the reduction, whether it was kept from earlier rather than made now). The CLI reduces
# every time (:func:`fresh_reduction`); the worker looks the key up among the owner's kept reductions first
# (:class:`jobs.reductions.KeptReductions`), and a kept part's matrices are never read.
ReduceFn = Callable[[str, Callable[[], ReducedPart]], tuple[ReducedPart, bool]]
KEY_VERSION = 1          # part of every reduction key: a change of what a reduction holds changes every key


def fresh_reduction(key: str, reduce: Callable[[], ReducedPart]) -> tuple[ReducedPart, bool]:
    """A :data:`ReduceFn` that keeps nothing: every part is reduced now."""
    return reduce(), False


def parts_reduced_in_job(spec: JobSpec) -> list[str]:
    """The names of an analysis job's parts that the job reduces (full, with ``reduce``), in spec order."""
    return [s.name for s in (spec.substructures or []) if s.reduce is not None] if spec.type == "analysis" else []


def spec_needs_blocks(spec: JobSpec) -> bool:
    """:func:`freefree.substructures.needs_blocks` read off the spec, before any matrix is loaded (a fluid set
    in a part reduced in the job, or a received part's stored mass blocks)."""
    return any((s.fluid_set and s.reduce is not None) or s.fluid_block is not None for s in spec.substructures or [])


def part_hashes(spec: JobSpec, name: str, sha256_of: Callable[[str], str]) -> dict[str, list]:
    """{field: [sha256 of its file, the matrix's name in it or None]} of part ``name``'s inputs (its drawing
    left out: viewers only); ``sha256_of(reference key)`` gives a file's hash."""
    out = {}
    for key, ref in spec.references().items():
        head, field = split_reference_key(key)
        if head == f"substructures[{name}]" and field != "drawing":
            out[field] = [sha256_of(key), ref.name]
    return out


def reduction_key(spec: JobSpec, name: str, hashes: Mapping[str, list]) -> str:
    """The key of part ``name``'s reduction: the sha256 of the canonical JSON (sorted keys, no spaces) of
    its inputs' hashes (:func:`part_hashes`), its reduce settings and what else the reduction depends on
    (its fluid set, ERD form, the eigen backend, whether mass blocks are carried). Equal keys, equal
    reductions; the part's name is not in it (a reduction kept under one name serves another)."""
    sub = next(s for s in spec.substructures if s.name == name)
    doc = {"version": KEY_VERSION, "inputs": dict(hashes), "reduce": sub.reduce.model_dump(mode="json"),
           "fluid_set": sub.fluid_set and [list(d) for d in sub.fluid_set],
           "erd": [sub.erd_point and list(sub.erd_point), sub.erd_components], "n_erd": _n_erd(sub),
           "backend": spec.eigen.backend, "blocks": spec_needs_blocks(spec)}
    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def _matrices_of(mats: dict) -> dict:
    """Keyword arguments shared by Model and SubstructureInput from one part's loaded matrices."""
    return {"dofs": mats["dof_table"], "M": mats["mass"], "K": mats["stiffness"],
            "geometric_stiffness": {k[len("geometric_stiffness."):]: v for k, v in mats.items()
                                    if k.startswith("geometric_stiffness.")},
            "damping": mats.get("damping")}


def reduce_settings(r) -> Optional[ReduceSettings]:
    """A part's ``reduce`` block as the core's :class:`ReduceSettings` (None: not reduced in the job)."""
    return None if r is None else ReduceSettings(
        boundary=[tuple(d) for d in r.boundary], n_modes=r.n_modes, cutoff_hz=r.cutoff_hz,
        residual_dofs=[tuple(d) for d in r.residual_dofs], damping=r.damping, damping_table=r.damping_table,
        output_dofs=None if r.output_dofs is None else [tuple(d) for d in r.output_dofs],
        reference_point=r.reference_point)


def _fluid_set(part) -> Optional[list]:
    """A part's (or the model's) fluid set as DOF tuples, None without one."""
    return [tuple(d) for d in part.fluid_set] if part.fluid_set else None


def _n_erd(sub) -> int:
    """R of a part's ERD-form addition: its number of ERD components (0 without one)."""
    return len(sub.erd_components or [])


def substructure_input(sub, mats: dict) -> SubstructureInput:
    reduce = reduce_settings(sub.reduce)
    kw = _matrices_of(mats)
    if mats.get("follower_correction") is not None:        # travels (and is reduced) with the K^g
        kw["geometric_stiffness"]["follower_correction"] = mats["follower_correction"]
    return SubstructureInput(name=sub.name, **kw, form=sub.form, n_boundary=sub.n_boundary,
                             fluid_set=_fluid_set(sub),
                             reduce=reduce, erd_stiffness=mats.get("erd_stiffness"),
                             n_erd=_n_erd(sub), dtm=mats.get("dtm"), dtm_dofs=mats.get("dtm_dofs"),
                             modal_rigid=mats.get("modal_rigid"),
                             fluid_blocks=(mats["fluid_block"], mats["structure_block"]) if mats.get("fluid_block")
                             is not None else None)


@dataclass
class LoadedModel:
    """What an analysis job loads: the model (one model, or the assembled substructures), the FRF output
    matrices by output name (an interface-force output: a function of the case's prestress list giving its
    OTM terms), each input's provenance, a summary per substructure (None for one model) and the drawing
    of the parts that brought one (None if none did)."""
    model: analysis.Model
    otms: dict[str, object]
    inputs: dict[str, dict]
    summaries: Optional[list]
    drawing: Optional[Drawing]


def _drawing(parts: dict[str, dict]) -> Optional[Drawing]:
    found = [p["drawing"] for p in parts.values() if p.get("drawing") is not None]
    return sum(found[1:], found[0]) if found else None


def reduce_job_part(spec: JobSpec, resolve: Resolver, name: str) -> ReducedPart:
    """The reduction of part ``name`` of an analysis job, from that part's inputs alone (read now): what a
    job does for each part it reduces and does not find kept, in the task that assembles or in a task of its
    own when a job's parts are reduced side by side (:func:`freefree.substructures.reduce_part` with the
    system's ``blocks``)."""
    head = f"substructures[{name}]"
    parts, _, _ = load_inputs(spec, resolve, only=head, drawings=False)
    sub_spec = next(s for s in spec.substructures if s.name == name)
    return reduce_part(substructure_input(sub_spec, parts[head]), spec.eigen.backend, spec_needs_blocks(spec))


def load_model(spec: JobSpec, resolve: Resolver, reduce: ReduceFn = fresh_reduction) -> LoadedModel:
    """Read the inputs of an analysis job and build its model (:class:`LoadedModel`); each part reduced in
    the job comes from ``reduce`` (its summary says whether it was ``reused`` and its ``key``), keyed by
    its inputs' hashes: the matrices of a part whose reduction ``reduce`` finds kept are not read at all
    (their provenance is recorded), those of one it reduces are read for the reduction alone
    (:func:`reduce_job_part`) and dropped after it."""
    reduced_here = parts_reduced_in_job(spec) if spec.model is None else []
    parts, otms, inputs = load_inputs(spec, resolve, not_read={f"substructures[{n}]" for n in reduced_here})
    if spec.model is not None:
        mats = parts["model"]
        kw = _matrices_of(mats)
        model = analysis.Model(
            dofs=kw["dofs"], mass=kw["M"], stiffness=kw["K"], geometric_stiffness=kw["geometric_stiffness"],
            follower_correction=mats.get("follower_correction"), erd_mass=mats.get("erd_mass"),
            erd_stiffness=mats.get("erd_stiffness"), damping=kw["damping"],
            fluid_set=_fluid_set(spec.model),
            labels=mats["_labels"])
        return LoadedModel(model, otms, inputs, None, _drawing(parts))
    reduced, kept = {}, {}
    for name in reduced_here:
        key = reduction_key(spec, name, part_hashes(spec, name, lambda k: inputs[k]["sha256"]))
        reduced[name], reused = reduce(key, lambda name=name: reduce_job_part(spec, resolve, name))
        kept[name] = {"reused": reused, "key": key}
    subs = [ReducedElsewhere(name=s.name, reduce=reduce_settings(s.reduce), fluid_set=_fluid_set(s), n_erd=_n_erd(s))
            if s.name in reduced else substructure_input(s, parts[f"substructures[{s.name}]"])
            for s in spec.substructures]
    system = assemble_system(subs, backend=spec.eigen.backend, reduced=reduced)
    for name, how in kept.items():
        system.summaries[name].update(how)
    for o in (spec.frf.outputs if spec.frf is not None else []):
        if o.substructure_dof is not None:
            otms[o.name] = substructure_dof_otm(system.assembly, o.substructure_dof.substructure,
                                                system.model.dofs.size, o.substructure_dof.dof)
        if o.interface_force is not None:
            f = o.interface_force
            otms[o.name] = (lambda prestress, f=f: interface_force_otm(
                system.assembly, f.substructure, system.model.dofs.size, f.component, point=f.point,
                prestress=prestress, viscous=spec.frf.damping.viscous))
    return LoadedModel(system.model, otms, inputs, system.summaries, _drawing(parts))


def frf_settings(spec: JobSpec, otms: dict, max_points: int,
                 chunk: Optional[tuple[int, int]] = None) -> Optional[analysis.FrfSettings]:
    if spec.frf is None:
        return None
    f = spec.frf
    outputs = [{"name": o.name, "dof": None if o.dof is None else list(o.dof), "otm": otms.get(o.name),
                "quantity": o.quantity, "unit": o.unit} for o in f.outputs]
    return analysis.FrfSettings(
        frequencies=f.frequencies.model_dump(exclude_none=True), excitation=[e.model_dump() for e in f.excitation],
        outputs=outputs, damping=f.damping.model_dump(exclude_none=True), method=f.method,
        residual_vectors=f.residual_vectors, max_points=max_points, backend=spec.eigen.backend, chunk=chunk)



def erd_settings(spec: JobSpec) -> analysis.ErdSettings:
    """The ERD point, the rigid components and the c-set of the spec."""
    return analysis.ErdSettings(spec.erd.point, spec.erd.components, [tuple(d) for d in spec.erd.cset])


def eigen_settings(spec: JobSpec, left_vectors: bool) -> analysis.EigenSettings:
    """The eigen solve of every case; ``left_vectors`` when a modal FRF of a follower case needs them."""
    e = spec.eigen
    return analysis.EigenSettings(n_modes=e.n_modes, method=e.method, backend=e.backend, shift_hz=e.shift_hz,
                                  rigid_tol_hz=e.rigid_tol_hz, tol=e.tol, shape_dofs=[tuple(d) for d in e.shape_dofs],
                                  left_vectors=left_vectors, refine=e.refine)


def case_specs(spec: JobSpec) -> list[analysis.CaseSpec]:
    """The prestress cases of the spec (the default case list when it names none)."""
    return [analysis.CaseSpec(c.name, c.prestress, bool(c.control), spec.control.method)
            for c in spec.resolved_cases()]
