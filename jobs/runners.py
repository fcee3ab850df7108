"""The runners of the three job types: spec -> result JSON, calling the numerical core.

:func:`run_job` is the one code path of every job: ``freefree run`` calls it in-process, the worker
(:mod:`jobs.execute`) in a Celery task, the validation suite and the tests directly. An analysis job gives
every case's modes, control block and frequency response; a reduce job (:func:`run_reduction`) and a liquid
job (:func:`run_liquid`) write matrices that the caller stores (:mod:`jobs.stored`).
"""
from __future__ import annotations

import datetime as _dt
import math
import platform
import re
import time
from importlib import metadata
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp

from freefree import analysis, fluids, frf
from freefree.errors import InputError
from freefree.factor import pardiso_available
from freefree.formats.drawing import Drawing
from freefree.modelcheck import check_cb
from freefree.shapes import encode as encode_shapes
from freefree.shapes import mode_shapes
from freefree.substructures import FLUID_BLOCK, STRUCTURE_BLOCK, reduced_cb, reduced_erd_form
from jobs.chunks import cases_of_chunk
from jobs.inputs import Resolver, load_input, load_inputs
from jobs.stored import cb_files
from jobs.translate import (ReduceFn, case_specs, eigen_settings, erd_settings, fresh_reduction, frf_settings,
                            load_model, substructure_input)
from schemas.spec import JobSpec

Progress = Callable[[str, float], None]
# where a case's mode-shape download goes: (case index, case name, the file's bytes) -> its reference in the
# result (the service: a stored file served at /v1/jobs/{id}/shapes; the CLI: a file beside the result)
ShapesSink = Callable[[int, str, bytes], dict]
DEFAULT_MAX_FREQUENCIES = frf.DEFAULT_MAX_POINTS


def _versions() -> dict[str, Optional[str]]:
    out: dict[str, Optional[str]] = {"python": platform.python_version()}
    for pkg in ("freefree", "numpy", "scipy", "pypardiso"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    out["pardiso_available"] = str(pardiso_available())
    return out


def run_job(spec: JobSpec, resolve: Resolver, progress: Optional[Progress] = None,
            max_frequencies: int = DEFAULT_MAX_FREQUENCIES, frf_chunk: Optional[tuple[int, int]] = None,
            output_dir: Optional[Path] = None, shapes_sink: Optional[ShapesSink] = None,
            reduce: ReduceFn = fresh_reduction, case_chunk: Optional[tuple[int, int]] = None) -> dict:
    """Run the spec; the result JSON. An analysis job: every case (modes, control, frequency response;
    with ``eigen.shapes`` and a ``shapes_sink``, the mode shapes at every grid, :func:`case_shapes`);
    a reduce job (:func:`run_reduction`): the CB model's matrices written to ``output_dir``; a liquid job
    (:func:`run_liquid`): the liquid's matrices written there.

    ``frf_chunk`` = (i, n): compute the frequency response on chunk i of n of the grid only (a partial result,
    joined with the others by :func:`join_chunks`). ``case_chunk`` = (i, n): analyse share i of n of the cases
    only (:func:`jobs.chunks.cases_of_chunk`; a partial result, joined by :func:`join_case_chunks`).
    ``reduce``: how each part reduced in the job gets its reduction (:data:`jobs.translate.ReduceFn`; by
    default it is reduced now)."""
    t0 = time.perf_counter()
    report = progress or (lambda stage, fraction: None)
    if spec.type == "reduce":
        return run_reduction(spec, resolve, output_dir, report=report)
    if spec.type == "liquid":
        return run_liquid(spec, resolve, output_dir, report=report)
    report("loading inputs", 0.0)
    loaded = load_model(spec, resolve, reduce)
    model, inputs, summaries = loaded.model, loaded.inputs, loaded.summaries
    response = frf_settings(spec, loaded.otms, max_frequencies, frf_chunk)
    report("ERD transformation", 0.1)
    erd_model = analysis.prepare(model, erd_settings(spec))
    eigen = eigen_settings(spec, left_vectors=response is not None and response.method == "modal")
    cases = list(enumerate(case_specs(spec)))
    if case_chunk is not None:
        cases = [cases[j] for j in cases_of_chunk(len(cases), *case_chunk)]
    partial = frf_chunk or case_chunk
    results = []
    for done, (i, case) in enumerate(cases):
        report(f"case {case.name}: control and eigen solve", 0.1 + 0.85 * done / len(cases))
        res = analysis.analyse_case(erd_model, case, eigen)
        if spec.eigen.shapes is not None and shapes_sink is not None:
            blob, summary = case_shapes(erd_model, res, spec.eigen.shapes.modes, spec.eigen.shapes.max_grids,
                                        loaded.drawing)
            res.report["shapes"] = {**summary, **shapes_sink(i, case.name, blob)}
        if response is not None:
            report(f"case {case.name}: frequency response", 0.1 + 0.85 * (done + 0.5) / len(cases))
            res.report["frf"] = analysis.analyse_frf(erd_model, res, response)
        results.append(res.report)
    report("done", 1.0)
    return {
        "name": spec.name,
        "erd": {"point": list(spec.erd.point), "components": list(erd_model.components),
                "cset": [list(d) for d in spec.erd.cset], "n_dof": model.dofs.size,
                "n_erd_system": int(erd_model.M.shape[0]), "transform_seconds": erd_model.seconds},
        "rigid_body_mass": erd_model.rigid_body_mass.to_dict(),
        **({"substructures": summaries} if summaries is not None else {}),
        "cases": results,
        **({"comparison": frf.comparison([(c["name"], c["frf"]["outputs"]) for c in results])}
           if response is not None and partial is None else {}),
        **({"partial": {"chunk": partial[0], "of": partial[1]}} if partial is not None else {}),
        "provenance": _provenance(spec, inputs, t0),
    }


def case_shapes(erd_model: analysis.ErdModel, case: analysis.CaseResult, n_modes: int, max_grids: int,
                drawing: Optional[Drawing] = None) -> tuple[bytes, dict]:
    """The mode-shape download of one case (:mod:`freefree.shapes`: the header names the case, its grids
    and coordinates, the free surface, each mode's number, frequency, eigenvalue, type and fluid energy
    fraction, and the drawing's edges between the grids it holds) and its summary for the result (modes,
    grids, decimated, edges, bytes)."""
    shapes = mode_shapes(case.solution.vectors, erd_model.X, erd_model.m_rows, erd_model.model.dofs, n_modes,
                         max_grids=max_grids, fluid_set=erd_model.model.fluid_set)
    keys = ("mode", "frequency_hz", "eigenvalue", "type", "unstable", "fluid_energy_fraction")
    modes = [{k: m.get(k) for k in keys} for m in case.modes[:shapes.values.shape[0]]]
    edges = shapes.edges(drawing.edges()) if drawing is not None else []
    blob = encode_shapes(to_json_ready({"case": case["name"], "modes": modes, **shapes.header(), "edges": edges}),
                         shapes.values)
    return blob, {"modes": len(modes), "grids": int(shapes.grids.size), "n_grids_model": shapes.n_grids_model,
                  "decimated": bool(shapes.grids.size < shapes.n_grids_model), "edges": len(edges),
                  "bytes": len(blob)}


def _provenance(spec: JobSpec, inputs: dict, t0: float) -> dict:
    return {"spec": spec.model_dump(mode="json"), "inputs": inputs, "versions": _versions(),
            "wall_seconds": time.perf_counter() - t0, "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat()}


def run_reduction(spec: JobSpec, resolve: Resolver, output_dir: Optional[Path], *,
                  report: Progress = lambda stage, fraction: None) -> dict:
    """A reduce job: the substructure's Craig-Bampton model (freefree.cb.craig_bampton), the model checks
    of it (freefree.modelcheck.check_cb) and its matrices written to ``output_dir`` (``result["files"]``:
    key -> path; the worker stores them as matrices, the CLI leaves them as files)."""
    if output_dir is None:
        raise InputError("a reduce job needs a folder for the CB matrices it writes")
    t0 = time.perf_counter()
    report("loading inputs", 0.0)
    parts, _, inputs = load_inputs(spec, resolve)
    sub_spec = spec.substructures[0]
    sub = substructure_input(sub_spec, parts[f"substructures[{sub_spec.name}]"])
    report("Craig-Bampton reduction", 0.2)
    cb = reduced_cb(sub, spec.eigen.backend, blocks=bool(sub.fluid_set))
    erd_form = None if sub.erd_stiffness is None else reduced_erd_form(sub, cb)
    fluid_blocks = [cb.extra.pop(k) for k in (FLUID_BLOCK, STRUCTURE_BLOCK)] if sub.fluid_set else None
    report("model checks", 0.7)
    check = check_cb(cb)
    files = cb_files(cb, Path(output_dir))
    template = {"name": sub_spec.name, "form": "cb", "n_boundary": cb.n_boundary}
    if erd_form is not None:                     # in the CB coordinates, for the same ERD point
        files["erd_stiffness"] = Path(output_dir) / "erd_stiffness.npz"
        sp.save_npz(files["erd_stiffness"], erd_form, compressed=False)
        template.update(erd_point=list(sub_spec.erd_point), erd_components=list(sub_spec.erd_components))
    if fluid_blocks is not None:                 # the fluid set's mass blocks in CB coordinates (mode typing)
        for key, A in zip(("fluid_block", "structure_block"), fluid_blocks):
            files[key] = Path(output_dir) / f"{key}.npy"
            np.save(files[key], np.ascontiguousarray(A, dtype=float), allow_pickle=False)
    report("done", 1.0)
    return {"name": spec.name, "type": "reduce", "substructure": sub_spec.name, "cb": cb.summary(),
            "n_boundary": cb.n_boundary, "check": check,
            "files": {k: str(v) for k, v in files.items()},
            "substructure_template": template,
            "provenance": _provenance(spec, inputs, t0)}


def build_liquid(spec: JobSpec, resolve: Resolver, inputs: dict):
    """The liquid of a liquid job (freefree.fluids.rigid_tank_liquid or beam_tank_liquid)."""
    q = spec.liquid
    common = dict(shape=q.shape, dims=q.dims, fill_height=q.fill_height, rho=q.density, g=q.gravity, n=q.mesh,
                  first_grid=q.first_grid)
    if q.on_grid is not None:
        return fluids.rigid_tank_liquid(**common, position=q.position or q.on_grid.position, grid=q.on_grid.grid,
                                        grid_position=q.on_grid.position)
    if q.on_wall_mesh is not None:
        walls, _ = load_input("liquid.on_wall_mesh.dof_table", q.on_wall_mesh.dof_table, resolve, inputs)
        shape = common.pop("shape")
        return fluids.wall_mesh_liquid(**common, wet_dofs=walls, position=q.position or (0.0, 0.0, 0.0), shape=shape)
    beam, _ = load_input("liquid.on_beam.dof_table", q.on_beam.dof_table, resolve, inputs)
    return fluids.beam_tank_liquid(**common, beam_dofs=beam, z_bottom=q.on_beam.z_bottom, axis_xy=q.on_beam.axis_xy)


def run_liquid(spec: JobSpec, resolve: Resolver, output_dir: Optional[Path], *,
               report: Progress = lambda stage, fraction: None) -> dict:
    """A liquid job: the liquid's absolute-coordinate mass and stiffness on [w; f] written to ``output_dir``
    with their DOF table, its mass properties, the lever-arm term alpha = -m g h about the coupling's reference
    point and the sloshing frequencies with the tank held fixed (a quality figure)."""
    if output_dir is None:
        raise InputError("a liquid job needs a folder for the matrices it writes")
    t0 = time.perf_counter()
    inputs: dict = {}
    report("building the liquid", 0.1)
    try:
        liquid = build_liquid(spec, resolve, inputs)
    except InputError as exc:
        raise InputError(f"liquid: {exc}") from None
    folder = Path(output_dir)
    folder.mkdir(parents=True, exist_ok=True)
    files = {"dof_table": folder / "dof_table.csv", "mass": folder / "mass.npy", "stiffness": folder / "stiffness.npy"}
    files["dof_table"].write_text(liquid.wf_table().to_csv())
    np.save(files["mass"], np.ascontiguousarray(liquid.mass), allow_pickle=False)
    np.save(files["stiffness"], np.ascontiguousarray(liquid.stiffness), allow_pickle=False)
    q = spec.liquid
    template = {"name": re.sub(r"[^A-Za-z0-9_.+ -]", "_", spec.name)[:100] or "liquid",
                "fluid_set": [list(d) for d in liquid.f_set]}
    if q.erd_point is not None:
        files["erd_stiffness"] = folder / "erd_stiffness.npz"
        sp.save_npz(files["erd_stiffness"], fluids.erd_form_stiffness(liquid, q.erd_point, q.erd_components),
                    compressed=False)
        template.update(erd_point=list(q.erd_point), erd_components=list(q.erd_components))
    h = float(liquid.cg[2] - liquid.grid_position[2])
    summary = liquid.summary()
    summary.update(reference_point=liquid.grid_position.tolist(), cg_height_above_reference=h,
                   alpha=-liquid.liquid_mass * liquid.g * h,
                   sloshing_frequencies_hz=liquid.sloshing_frequencies_hz(6).tolist(),
                   w_set=[list(d) for d in liquid.w_set], n_fluid=liquid.dofs.size)
    if spec.liquid.erd_point is not None:
        summary["alpha_about_erd_point"] = -liquid.liquid_mass * liquid.g * float(liquid.cg[2] - spec.liquid.erd_point[2])
    report("done", 1.0)
    return {"name": spec.name, "type": "liquid", "liquid": summary,
            "files": {k: str(v) for k, v in files.items()},
            "substructure_template": template,
            "provenance": _provenance(spec, inputs, t0)}


def to_json_ready(obj):
    """numpy scalars/arrays -> Python, for json.dumps; NaN and infinities -> None (JSON has neither)."""
    kind = type(obj)
    if kind is float:                     # most of a result: curves and tables already in lists
        return obj if math.isfinite(obj) else None
    if kind is int or kind is str or obj is None:
        return obj
    if isinstance(obj, dict):
        return {k: to_json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _array_ready(obj)
    if isinstance(obj, np.generic):
        return to_json_ready(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _array_ready(a: np.ndarray):
    """An array as nested lists, a real one in one pass (None where it is not finite)."""
    if a.dtype.kind in "biu":
        return a.tolist()
    if a.dtype.kind == "f":
        finite = np.isfinite(a)
        return a.tolist() if finite.all() else np.where(finite, a.astype(object), None).tolist()
    return to_json_ready(a.tolist())


def _in_order(partials: list[dict]) -> list[dict]:
    """The partial results of chunks 0..n-1 sorted by chunk (a missing or doubled chunk is an error)."""
    parts = sorted(partials, key=lambda r: r["partial"]["chunk"])
    n = parts[0]["partial"]["of"]
    if [p["partial"]["chunk"] for p in parts] != list(range(n)):
        raise ValueError(f"expected the partial results of chunks 0..{n - 1}, got "
                         f"{[p['partial']['chunk'] for p in parts]}")
    return parts


def _joined_provenance(parts: list[dict], **split) -> dict:
    """The first chunk's provenance, with the slowest chunk's wall time and how the job was split."""
    return dict(parts[0]["provenance"], wall_seconds=max(p["provenance"]["wall_seconds"] for p in parts), **split)


def join_case_chunks(partials: list[dict]) -> dict:
    """One result from the partial results of an analysis job's case tasks (any order): the cases in spec
    order, the comparison block recomputed over all of them. Each task assembles the same system and runs
    the same ERD transformation, and every case is analysed on its own, so the joined result equals a
    single-task run to round-off (bit for bit in the tests), except for what a case's ``solver`` block says
    of its task: the first case of each task computes its own fill ordering where a single task reuses
    the first case's (``fill_ordering_reused``)."""
    parts = _in_order(partials)
    joined = {k: v for k, v in parts[0].items() if k != "partial"}
    joined["cases"] = [c for p in parts for c in p["cases"]]
    if all("frf" in c for c in joined["cases"]):
        joined["comparison"] = frf.comparison([(c["name"], c["frf"]["outputs"]) for c in joined["cases"]])
    joined["provenance"] = _joined_provenance(parts, case_tasks=len(parts))
    return joined


def join_chunks(partials: list[dict]) -> dict:
    """One result from the partial results of the chunks of a direct FRF (any order): the frequency axis
    and every curve concatenated, peaks and the comparison block recomputed. Each frequency is solved on
    its own, so the joined result equals a single-task run."""
    parts = _in_order(partials)
    n = len(parts)
    joined = {k: v for k, v in parts[0].items() if k != "partial"}
    cases = []
    for ci, case in enumerate(parts[0]["cases"]):
        blocks = [p["cases"][ci]["frf"] for p in parts]
        freqs = np.concatenate([b["frequency_hz"] for b in blocks])
        curves = []
        for oi, first in enumerate(blocks[0]["outputs"]):
            values = np.concatenate([np.asarray(b["outputs"][oi]["real"]) + 1j * np.asarray(b["outputs"][oi]["imag"])
                                     for b in blocks])
            curves.append(frf.curve(first["name"], first["quantity"], freqs, values, first.get("unit", "")))
        block = dict(blocks[0], frequency_hz=freqs.tolist(), outputs=curves)
        block["solver"] = dict(blocks[0].get("solver", {}), chunks=n,
                               seconds_per_chunk=[b.get("solver", {}).get("seconds") for b in blocks])
        cases.append(dict(case, frf=block))
    joined["cases"] = cases
    joined["comparison"] = frf.comparison([(c["name"], c["frf"]["outputs"]) for c in cases])
    joined["provenance"] = _joined_provenance(parts, chunks=n)
    return joined

