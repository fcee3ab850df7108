"""``freefree example``: write the inputs and job specs of the examples into a folder.

The launcher as the paper's workflow through a job: two substructures, "vehicle" (the wet
launcher without the payload: core stage, LOX and LH2 liquids on the core's cross-sections, boosters,
upper composite, ring arms; full, with its free-surface f-set) and "payload" (the payload frame, full, with
a ``reduce`` block: the job reduces it to a Craig-Bampton model on its 4-grid interface ring; the reduce job
stores it with 1 % modal damping), each with its dead-load K^g for thrust/mass = 4.5 g. The analysis spec (``launcher.json``)
assembles them, controls the pendulum modes and recovers the payload interface lateral force over 1-54 Hz
(1 % modal damping on every system mode) for K and K + K^g_dead, each with and without control. ``launcher_prestress.json`` compares
the paper's four prestress cases, controlled: K, K + K^g_dead, K + K^g_follower + K^cor (the tanks' ullage
pressure) and all together (nonsymmetric: modal superposition on the right and left modes). ``payload_reduce.json`` is the
reduce-and-check job of the payload alone. ``launcher_reduced.json`` reduces the vehicle in the job as well (two
parts to reduce: the service runs the reductions side by side and keeps them for later jobs).

The shell-tank launcher (``write_shell_launcher_job``): the tanks as closed shells with their liquids on the
wall meshes, both substructures reduced in the job with frequency-dependent viscous damping, the paper's
booster-oscillation load case in its four prestress cases and the control comparison.

The box tank (``write_box_tank_job``) as an analysis job: the paper's tank with water, its flexible 1 mm walls
as shell quads (their drawing beside the matrices), free (the two pendulum modes unstable) and controlled, with
the first modes' shapes at every grid (``eigen.shapes``) for the portal's viewer.
"""
from __future__ import annotations

import json
from pathlib import Path

import scipy.sparse as sp

from freefree.builders.launcher import generic_launcher
from freefree.formats.drawing import Drawing, write_drawing
from freefree.formats.matrices import write_dof_table
from jobs.stored import substructure_entry

LAUNCHER_CASES = [("K, no control", [], False), ("K, control", [], True),
                  ("K+Kg_dead, no control", ["dead"], False), ("K+Kg_dead, control", ["dead"], True)]
FOLLOWER = ["follower", "follower_correction"]
FOLLOWER_CASES = [("K", [], True), ("K+Kg_dead", ["dead"], True), ("K+Kg_follower+Kcor", FOLLOWER, True),
                  ("all: K+Kg_dead+Kg_follower+Kcor", ["dead"] + FOLLOWER, True)]


def _save_npz(path: Path, A) -> dict:
    sp.save_npz(path, sp.csr_matrix(A), compressed=True)
    return {"path": f"{path.parent.name}/{path.name}"}


def _substructure_files(folder: Path, sub, drawing: Drawing | None = None) -> dict:
    """Write a :class:`freefree.substructures.SubstructureInput`'s matrices (and its drawing); its
    ``substructures`` entry."""
    folder.mkdir(parents=True, exist_ok=True)
    write_dof_table(folder / "dof_table.csv", sub.dofs)
    refs = {"dof_table": {"path": f"{folder.name}/dof_table.csv"}, "mass": _save_npz(folder / "mass.npz", sub.M),
            "stiffness": _save_npz(folder / "stiffness.npz", sub.K)}
    if drawing is not None:
        write_drawing(folder / "drawing.csv", drawing)
        refs["drawing"] = {"path": f"{folder.name}/drawing.csv"}
    for k, A in sub.geometric_stiffness.items():
        key = k if k == "follower_correction" else f"geometric_stiffness.{k}"
        refs[key] = _save_npz(folder / ("kcor.npz" if k == "follower_correction" else f"kg_{k}.npz"), A)
    template = {"name": sub.name}
    if sub.fluid_set:
        template["fluid_set"] = [list(map(int, d)) for d in sub.fluid_set]
    if sub.reduce is not None:
        r = sub.reduce
        template["reduce"] = {"boundary": [list(map(int, d)) for d in r.boundary], "cutoff_hz": r.cutoff_hz,
                              "damping": r.damping, "reference_point": [float(v) for v in r.reference_point]}
        if r.n_modes is not None:
            template["reduce"]["n_modes"] = int(r.n_modes)
        if r.damping_table is not None:
            template["reduce"].pop("damping")
            template["reduce"]["damping_table"] = [[float(f), float(z)] for f, z in r.damping_table]
    return substructure_entry(template, refs)


def write_launcher_job(folder: Path, fluid_mesh: int = 3) -> dict[str, Path]:
    """Write the launcher's substructure inputs and its three job specs into ``folder``; return the spec paths
    ({"analysis": launcher.json, "prestress": launcher_prestress.json, "reduce": payload_reduce.json,
    "reduced": launcher_reduced.json, :func:`both_reduced`})."""
    folder.mkdir(parents=True, exist_ok=True)
    L = generic_launcher(fluid_mesh=fluid_mesh)
    vehicle, payload = L.substructure_inputs()
    drawings = L.drawings()
    subs = [_substructure_files(folder / "vehicle", vehicle, drawings["vehicle"]),
            _substructure_files(folder / "payload", payload, drawings["payload"])]
    # the analyses damp every system mode by 1 % (frf.damping.modal); the payload's own CB modal damping (in
    # the reduce job's stored model) would be used only with frf.damping.viscous
    undamped_payload = dict(subs[1], reduce={k: v for k, v in subs[1]["reduce"].items() if k != "damping"})
    erd = {"point": [float(v) for v in L.erd.point], "components": list(L.erd.components),
           "cset": [list(map(int, d)) for d in L.erd.cset]}
    analysis = {
        "name": "generic launcher, 4.5 g",
        "substructures": [subs[0], undamped_payload],
        "erd": erd,
        "control": {"enabled": True, "method": "force"},
        "eigen": {"n_modes": 220, "method": "dense"},
        "cases": [{"name": n, "prestress": p, "control": c} for n, p, c in LAUNCHER_CASES],
        "frf": {"frequencies": {"start": 1.0, "stop": 54.0, "count": 400, "clustered": True},
                "damping": {"modal": 0.01}, "method": "modal", "residual_vectors": True,
                "excitation": [{"dof": [int(L.engine_grid), 1], "amplitude": 1.0}],
                "outputs": [{"name": "payload_iface_Fx", "unit": "N/N",
                             "interface_force": {"substructure": "payload", "component": 1}}]},
    }
    # the paper's four prestress cases (all controlled); the follower pair makes the system nonsymmetric: the
    # modal superposition runs on its right and left modes (bi-orthonormal) with the residual flexibility
    follower = dict(analysis, name="generic launcher, 4.5 g, prestress cases",
                    cases=[{"name": n, "prestress": p, "control": c} for n, p, c in FOLLOWER_CASES])
    reduce = {"type": "reduce", "name": "payload", "substructures": [subs[1]]}
    paths = {"analysis": folder / "launcher.json", "prestress": folder / "launcher_prestress.json",
             "reduce": folder / "payload_reduce.json", "reduced": folder / "launcher_reduced.json"}
    paths["analysis"].write_text(json.dumps(analysis, indent=1) + "\n")
    paths["prestress"].write_text(json.dumps(follower, indent=1) + "\n")
    paths["reduce"].write_text(json.dumps(reduce, indent=1) + "\n")
    paths["reduced"].write_text(json.dumps(both_reduced(analysis), indent=1) + "\n")
    return paths


def both_reduced(analysis: dict, vehicle_cutoff_hz: float = 150.0) -> dict:
    """The launcher analysis with the vehicle reduced in the job too (``launcher_reduced.json``): its boundary
    is the payload interface ring, the ERD c-set and the excitation DOF, its liquids' free surfaces inside
    (typed through the reduction by their mass blocks). Two parts to reduce: the service reduces them side
    by side, one worker task each, and a later job with the same parts reuses both."""
    vehicle, payload = analysis["substructures"]
    ring = sorted({g for g, _ in payload["reduce"]["boundary"]})
    boundary = [[g, c] for g in ring for c in range(1, 7)]
    for dof in analysis["erd"]["cset"] + [e["dof"] for e in analysis["frf"]["excitation"]]:
        if list(dof) not in boundary:
            boundary.append(list(dof))
    vehicle = dict(vehicle, reduce={"boundary": boundary, "cutoff_hz": vehicle_cutoff_hz})
    return dict(analysis, name=analysis["name"] + ", both parts reduced in the job",
                substructures=[vehicle, payload], eigen=dict(analysis["eigen"], n_modes=120))


SHELL_PRESTRESS_CASES = FOLLOWER_CASES
SHELL_CONTROL_CASES = [("all, no control", ["dead"] + FOLLOWER, False), ("all, control", ["dead"] + FOLLOWER, True)]


def booster_oscillation(tops) -> list[dict]:
    """The booster-oscillation excitation: a unit lateral force at each booster top, out of phase in the
    boosters' own radial frames (one pushed away from the core while the other is pulled towards it), i.e.
    the same +x force in the basic frame on both: antisymmetric about the y-z plane, so it drives the lateral
    (x-z) modes and the payload's Fx. (In phase, both outward, the pair is symmetric and Fx vanishes.)"""
    return [{"dof": [int(g), 1], "amplitude": 1.0} for g in tops]


def write_shell_launcher_job(folder: Path, fluid_mesh: int = 2, cutoff_hz: float = 80.0,
                             n_modes: int = 200) -> dict[str, Path]:
    """Write the shell-tank launcher (:func:`freefree.builders.shell_launcher.shell_launcher`) as two
    substructures, both reduced in the job by Craig-Bampton with frequency-dependent viscous modal damping on
    their kept modes (``reduce.damping_table``: :data:`freefree.builders.shell_launcher.DAMPING_TABLE`)
    ("vehicle": the wet launcher without the payload, boundary at the payload ring, the c-set grids and the
    booster tops; "payload" on its ring), and two analysis specs: ``shell_launcher_prestress.json``, the
    paper's four prestress cases (controlled) under the booster-oscillation load over 30-54 Hz, and
    ``shell_launcher_control.json``, all prestress together without and with control over 1-54 Hz; both
    recover the payload's interface force Fx. The vehicle keeps its fixed-interface modes below ``cutoff_hz``, at
    most ``n_modes`` (one Lanczos run of that many). Returns the spec paths."""
    from freefree.builders.shell_launcher import shell_launcher
    folder.mkdir(parents=True, exist_ok=True)
    L = shell_launcher(fluid_mesh=fluid_mesh)
    vehicle, payload = L.substructure_inputs(L.vehicle_reduce(cutoff_hz=cutoff_hz, n_modes=n_modes))
    drawings = L.drawings()
    subs = [_substructure_files(folder / "shell_vehicle", vehicle, drawings["vehicle"]),
            _substructure_files(folder / "shell_payload", payload, drawings["payload"])]
    return _write_shell_specs(folder, "shell_launcher", "shell launcher", L, subs)


def write_shell_campaign_job(folder: Path, fluid_mesh: int = 2) -> dict[str, Path]:
    """Write the shell-tank launcher's campaign form (:mod:`freefree.builders.shell_campaign`): the vehicle as
    three parts, "LH2 tank" and "LOX tank" (each tank's shell, spiders and liquid) and "core" (beams, boosters,
    ring arms), each reduced in the job on the grids it shares with the others (the core also on the c-set
    grids, the booster tops and the payload ring; the tanks' modes below 80 Hz, the core's below 200 Hz:
    :data:`freefree.builders.shell_campaign.PART_REDUCTION`), and "payload" as in
    :func:`write_shell_launcher_job` (the same files: the same reduction). The analyses are that function's two:
    ``shell_campaign_prestress.json`` (the four prestress cases) and ``shell_campaign_control.json`` (control
    vs no control). Four parts to reduce: the service sends one chunk task per part, the costliest first, and
    any later job of the owner with the same parts (the other spec, or the same again) reuses all four
    reductions. Returns the spec paths."""
    from freefree.builders.shell_campaign import campaign_inputs, part_drawings
    from freefree.builders.shell_launcher import shell_launcher
    folder.mkdir(parents=True, exist_ok=True)
    L = shell_launcher(fluid_mesh=fluid_mesh)
    drawings = part_drawings(L)
    subs = [_substructure_files(folder / ("shell_payload" if sub.name == "payload" else
                                          "campaign_" + sub.name.lower().replace(" ", "_")), sub, drawings[sub.name])
            for sub in campaign_inputs(L)]
    return _write_shell_specs(folder, "shell_campaign", "shell launcher campaign", L, subs)


def _write_shell_specs(folder: Path, stem: str, title: str, L, subs: list[dict]) -> dict[str, Path]:
    """Write the shell launcher's two analyses on the substructure entries ``subs`` as ``<stem>_prestress.json``
    (the four prestress cases, controlled, 30-54 Hz) and ``<stem>_control.json`` (all prestress without and
    with control, 1-54 Hz), both under the booster-oscillation load with the payload's interface force Fx;
    their paths by kind."""
    erd = {"point": [float(v) for v in L.erd.point], "components": list(L.erd.components),
           "cset": [list(map(int, d)) for d in L.erd.cset]}
    frf_block = {"damping": {"viscous": True}, "method": "modal", "residual_vectors": True,
                 "excitation": booster_oscillation(L.booster_tops),
                 "outputs": [{"name": "payload_iface_Fx", "unit": "N/N",
                              "interface_force": {"substructure": "payload", "component": 1}}]}
    base = {"substructures": subs, "erd": erd, "control": {"enabled": True, "method": "force"},
            "eigen": {"n_modes": 180, "method": "dense"}}
    prestress = dict(base, name=f"{title}, 4.5 g, booster oscillation, prestress cases",
                     cases=[{"name": n, "prestress": p, "control": c} for n, p, c in SHELL_PRESTRESS_CASES],
                     frf=dict(frf_block, frequencies={"start": 30.0, "stop": 54.0, "count": 97, "clustered": True,
                                                   "points_per_mode": 3}))
    control = dict(base, name=f"{title}, 4.5 g, booster oscillation, control vs no control",
                   cases=[{"name": n, "prestress": p, "control": c} for n, p, c in SHELL_CONTROL_CASES],
                   frf=dict(frf_block, frequencies={"start": 1.0, "stop": 54.0, "count": 160, "clustered": True,
                                                 "points_per_mode": 3}))
    paths = {"prestress": folder / f"{stem}_prestress.json", "control": folder / f"{stem}_control.json"}
    for key, spec in (("prestress", prestress), ("control", control)):
        paths[key].write_text(json.dumps(spec, indent=1) + "\n")
    return paths


BOX_TANK_CASES = [("free", False), ("controlled", True)]


def write_box_tank_job(folder: Path, n: int = 6, walls: str = "flexible", shape_modes: int = 8) -> Path:
    """Write the box tank's matrices (``box_tank/``: DOF table, mass, stiffness, the ERD-form stiffness of the
    flexible walls' hydrostatic load, the walls' drawing) and its analysis spec ``box_tank.json`` (cases "free"
    and "controlled", the first ``shape_modes`` mode shapes) into ``folder``; return the spec's path. ``n``:
    elements across the tank (liquid and walls); ``walls``: "flexible" (shell walls) or "rigid" (one grid)."""
    from freefree.builders.box_tank import flexible_box_tank, rigid_box_tank
    tank = flexible_box_tank(n=n) if walls == "flexible" else rigid_box_tank(n=n)
    data = folder / "box_tank"
    data.mkdir(parents=True, exist_ok=True)
    m = tank.model
    write_dof_table(data / "dofs.csv", m.dofs)
    model = {"dof_table": {"path": "box_tank/dofs.csv"}}
    for key, A in (("mass", m.mass), ("stiffness", m.stiffness), ("erd_stiffness", m.erd_stiffness)):
        if A is not None:
            model[key] = _save_npz(data / f"{key}.npz", A)
    if tank.structure.drawing is not None:
        write_drawing(data / "drawing.csv", tank.structure.drawing)
        model["drawing"] = {"path": "box_tank/drawing.csv"}
    model["fluid_set"] = [list(map(int, d)) for d in m.fluid_set]
    spec = {
        "name": f"box tank: water, {'flexible 1 mm' if walls == 'flexible' else 'rigid'} walls",
        "model": model,
        "erd": {"point": [float(v) for v in tank.erd.point], "components": list(tank.erd.components),
                "cset": [list(map(int, d)) for d in tank.erd.cset]},
        "control": {"enabled": True, "method": "force"},
        "eigen": {"n_modes": max(12, shape_modes), "shapes": {"modes": shape_modes}},
        "cases": [{"name": name, "prestress": [], "control": c} for name, c in BOX_TANK_CASES],
    }
    path = folder / "box_tank.json"
    path.write_text(json.dumps(spec, indent=1) + "\n")
    return path


__all__ = ["write_launcher_job", "both_reduced", "write_shell_launcher_job", "write_shell_campaign_job",
           "write_box_tank_job",
           "booster_oscillation", "LAUNCHER_CASES", "BOX_TANK_CASES"]
