"""The fluid builder as a job (type "liquid"): stored liquid matrices that a later job assembles as a
substructure, checked against closed forms and against freefree.fluids.merge (issue 5)."""
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from cli.main import main
from freefree import fluids
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare
from freefree.builders.beam3d import beam3d
from freefree.errors import InputError
from freefree.formats.matrices import read_dof_table, write_dof_table
from schemas.spec import parse_spec, parse_spec_json
from jobs.inputs import local_resolver
from jobs.runners import run_job
from jobs.stored import finish_stored

G = 9.81


def run_stored(folder: Path, spec: dict, name: str) -> dict:
    """Run a liquid (or reduce) job in-process; files as paths relative to ``folder``."""
    path = folder / f"{name}.json"
    path.write_text(json.dumps(spec))
    raw = run_job(parse_spec_json(path.read_text()), local_resolver(folder), output_dir=folder / name)
    return finish_stored(raw, {k: {"path": str(Path(p).relative_to(folder))} for k, p in raw["files"].items()})


def write_structure(folder: Path, name: str, model) -> dict:
    d = folder / name
    d.mkdir(parents=True, exist_ok=True)
    write_dof_table(d / "dofs.csv", model.dofs)
    sp.save_npz(d / "M.npz", sp.csr_matrix(model.mass))
    sp.save_npz(d / "K.npz", sp.csr_matrix(model.stiffness))
    entry = {"name": name, "dof_table": {"path": f"{name}/dofs.csv"}, "mass": {"path": f"{name}/M.npz"},
             "stiffness": {"path": f"{name}/K.npz"}}
    if model.geometric_stiffness:
        sp.save_npz(d / "KG.npz", sp.csr_matrix(model.geometric_stiffness["dead"]))
        entry["geometric_stiffness"] = {"dead": {"path": f"{name}/KG.npz"}}
    return entry


BOX = {"shape": "box", "dims": [1.0, 0.6, 1.0], "fill_height": 0.5, "density": 1000.0, "gravity": G,
       "on_grid": {"grid": 1, "position": [0.0, 0.0, 0.0]}}


def box_closed_form(a=1.0, b=0.6, h=0.5, n=4):
    k = sorted(np.pi * np.hypot(i / a, j / b) for i in range(4) for j in range(4) if i + j)
    return np.array([np.sqrt(G * kk * np.tanh(kk * h)) / (2 * np.pi) for kk in k[:n]])


def test_liquid_job_gives_the_closed_form_sloshing_mass_and_lever_arm(tmp_path):
    result = run_stored(tmp_path, {"type": "liquid", "name": "box", "liquid": BOX}, "box")
    q = result["liquid"]
    assert q["mass"] == pytest.approx(1000.0 * 1.0 * 0.6 * 0.5, rel=1e-12)
    np.testing.assert_allclose(q["cg"], [0.0, 0.0, 0.25], atol=1e-12)
    assert q["alpha"] == pytest.approx(-300.0 * G * 0.25, rel=1e-9)
    np.testing.assert_allclose(q["sloshing_frequencies_hz"][:4], box_closed_form(), rtol=0.01)
    sub = result["substructure_spec"]
    assert sub["fluid_set"] and all(c == 3 for _, c in sub["fluid_set"])
    assert (tmp_path / sub["mass"]["path"]).is_file()
    n_rows = len((tmp_path / sub["dof_table"]["path"]).read_text().splitlines()) - 1
    assert n_rows == 6 + q["n_fluid"]


def test_stored_liquid_assembled_as_a_substructure_equals_merge(tmp_path):
    """Rigid tank (wall mass on grid 1) + the stored liquid, assembled at grid 1 by a job, against
    fluids.merge of the same tank and liquid analysed directly; with and without control."""
    liquid = fluids.rigid_tank_liquid("box", (1.0, 0.6, 1.0), 0.5, 1000.0, G, grid=1)
    wall = fluids.rigid_tank(liquid, wall_mass=80.0, wall_cg=(0.0, 0.0, 0.5), wall_inertia_cg=(9.0, 7.0, 6.0))
    stored = run_stored(tmp_path, {"type": "liquid", "name": "water", "liquid": BOX}, "water")
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6], "cset": [[1, c] for c in range(1, 7)]}
    cases = [{"name": "uncontrolled", "prestress": [], "control": False},
             {"name": "controlled", "prestress": [], "control": True}]
    spec = {"substructures": [write_structure(tmp_path, "wall", wall), stored["substructure_spec"]], "erd": erd,
            "eigen": {"n_modes": 20, "method": "dense"}, "cases": cases}
    path = tmp_path / "tank.json"
    path.write_text(json.dumps(spec))
    result = run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path))
    em = prepare(fluids.merge(wall, [liquid]).to_model(), ErdSettings((0, 0, 0), (1, 2, 3, 4, 5, 6),
                                                                      [(1, c) for c in range(1, 7)]))
    for case, control in zip(result["cases"], (False, True)):
        ref = analyse_case(em, CaseSpec(case["name"], [], control), EigenSettings(20, method="dense"))
        np.testing.assert_allclose([m["eigenvalue"] for m in case["modes"]], [m["eigenvalue"] for m in ref["modes"]],
                                   rtol=1e-9, atol=1e-9)
        assert [m["type"] for m in case["modes"]] == [m["type"] for m in ref["modes"]]
    unc, ctl = result["cases"]
    # K_rr = -m g h on the lateral rotations (liquid c.g. 0.25 m above the grid, ERD point at the grid)
    krr = np.array(ctl["control"]["krr_before"])
    np.testing.assert_allclose([krr[3, 3], krr[4, 4]], -300.0 * G * 0.25, rtol=1e-9)
    assert sum(m["type"] == "unstable" for m in unc["modes"]) == 2
    assert sum(m["type"] == "rigid" for m in ctl["modes"]) == 6 and ctl["max_rigid_frequency_hz"] < 1e-5
    assert any(m["type"] == "fluid" for m in ctl["modes"])


def test_liquid_on_a_beam_through_jobs_equals_merge_and_names_bad_parts(tmp_path, capsys):
    nodes = np.column_stack([np.zeros(9), np.zeros(9), np.linspace(0.0, 8.0, 9)])
    beam = beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.05, Iy=0.02, Iz=0.02, J=0.04, mass_per_length=120.0,
                  first_grid=1)
    entry = write_structure(tmp_path, "beam", beam)
    liquid_spec = {"shape": "cylinder", "dims": [1.0, 3.0], "fill_height": 2.0, "density": 1140.0,
                   "gravity": 4.5 * G, "on_beam": {"dof_table": entry["dof_table"], "z_bottom": 2.0}}
    spec_path = tmp_path / "lox.json"
    spec_path.write_text(json.dumps({"type": "liquid", "name": "LOX", "liquid": liquid_spec}))
    out = tmp_path / "lox_result.json"
    assert main(["run", str(spec_path), "-o", str(out)]) == 0          # the CLI writes the matrices
    stored = json.loads(out.read_text())
    assert "liquid LOX: mass" in capsys.readouterr().out
    sub = stored["substructure_spec"]
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6],
           "cset": [[1, 1], [1, 2], [1, 3], [1, 6], [9, 1], [9, 2]]}
    job = {"substructures": [entry, sub], "erd": erd, "eigen": {"n_modes": 30, "method": "dense"},
           "cases": [{"name": "controlled", "prestress": [], "control": True}]}
    path = tmp_path / "job.json"
    path.write_text(json.dumps(job))
    result = run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path))
    lq = fluids.beam_tank_liquid("cylinder", (1.0, 3.0), 2.0, 1140.0, 4.5 * G, beam.dofs, z_bottom=2.0)
    em = prepare(fluids.merge(beam, [lq]).to_model(), ErdSettings((0, 0, 0), (1, 2, 3, 4, 5, 6),
                                                                  [tuple(d) for d in erd["cset"]]))
    ref = analyse_case(em, CaseSpec("controlled", [], True), EigenSettings(30, method="dense"))
    np.testing.assert_allclose([m["frequency_hz"] for m in result["cases"][0]["modes"]],
                               [m["frequency_hz"] for m in ref["modes"]], rtol=1e-9, atol=1e-7)
    # bad parts: a tank off the beam, a fill above the tank, a negative density
    off = dict(liquid_spec, on_beam={"dof_table": entry["dof_table"], "z_bottom": 20.0})
    spec_path.write_text(json.dumps({"type": "liquid", "name": "off", "liquid": off}))
    with pytest.raises(InputError, match="liquid: beam_tank_liquid: the tank .* does not overlap the beam"):
        run_job(parse_spec_json(spec_path.read_text()), local_resolver(tmp_path), output_dir=tmp_path / "o")
    with pytest.raises(ValueError, match="fill_height 4.0 is above the tank"):
        parse_spec({"type": "liquid", "liquid": dict(liquid_spec, fill_height=4.0)})
    with pytest.raises(ValueError, match="density"):
        parse_spec({"type": "liquid", "liquid": dict(liquid_spec, density=-1.0)})
    with pytest.raises(ValueError, match="exactly one coupling"):
        parse_spec({"type": "liquid", "liquid": {k: v for k, v in liquid_spec.items() if k != "on_beam"}})
    with pytest.raises(ValueError, match="liquid job takes 'liquid'"):
        parse_spec({"type": "liquid", "liquid": liquid_spec, "erd": erd})


def test_flexible_box_tank_through_jobs_equals_the_builder(tmp_path):
    """The paper's box tank with shell walls: the walls as a substructure, the liquid from a liquid job on the
    wall mesh (coupling 3, with its ERD-form stiffness about the ERD point), assembled by an analysis job;
    equal to freefree.builders.box_tank.flexible_box_tank analysed directly."""
    from freefree.builders.box_tank import A, B, FILL, HEIGHT, RHO_WATER, flexible_box_tank
    tank = flexible_box_tank(n=4)
    walls = write_structure(tmp_path, "walls", tank.structure)
    liquid = {"shape": "box", "dims": [A, B, HEIGHT], "fill_height": FILL, "density": RHO_WATER, "gravity": G,
              "mesh": 4, "first_grid": 100001, "on_wall_mesh": {"dof_table": walls["dof_table"]},
              "erd_point": [0.0, 0.0, 0.0]}
    stored = run_stored(tmp_path, {"type": "liquid", "name": "water", "liquid": liquid}, "water")
    sub = stored["substructure_spec"]
    assert "erd_stiffness" in sub and sub["erd_point"] == [0.0, 0.0, 0.0]
    assert stored["liquid"]["alpha_about_erd_point"] == pytest.approx(-7.848, rel=1e-12)
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6], "cset": [list(d) for d in tank.erd.cset]}
    cases = [{"name": "free", "prestress": [], "control": False}, {"name": "control", "prestress": [], "control": True}]
    job = {"substructures": [walls, sub], "erd": erd, "eigen": {"n_modes": 30}, "cases": cases}
    path = tmp_path / "tank.json"
    path.write_text(json.dumps(job))
    result = run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path))
    em = prepare(tank.model, tank.erd)
    for case, control in zip(result["cases"], (False, True)):
        ref = analyse_case(em, CaseSpec(case["name"], [], control), EigenSettings(30))
        np.testing.assert_allclose([m["frequency_hz"] for m in case["modes"][6:]],
                                   [m["frequency_hz"] for m in ref["modes"][6:]], rtol=1e-8)
        assert [m["type"] for m in case["modes"]] == [m["type"] for m in ref["modes"]]
    krr = np.array(result["cases"][1]["control"]["krr_before"])
    np.testing.assert_allclose([krr[3, 3], krr[4, 4]], -7.848, rtol=1e-7)        # shell round-off
    assert sum(m["type"] == "unstable" for m in result["cases"][0]["modes"]) == 2
    # the ERD-form stiffness is tied to its ERD point
    job["erd"] = dict(erd, point=[0.0, 0.0, 0.1])
    with pytest.raises(ValueError, match="erd_stiffness was made for ERD point"):
        parse_spec(job)
    with pytest.raises(ValueError, match="on_wall_mesh needs erd_point"):
        parse_spec({"type": "liquid", "liquid": {k: v for k, v in liquid.items() if k != "erd_point"}})


def test_the_worker_stores_a_liquid_jobs_files_as_matrices(tmp_path):
    """What the worker does with a liquid job's files (jobs.stored.store_cb_files): each becomes a stored
    matrix of the job's owner, described like an upload (the ERD-form one is (R + n) square)."""
    from jobs.store import Store
    from jobs.stored import store_cb_files
    spec = {"type": "liquid", "name": "water", "liquid": dict(BOX, erd_point=[0.0, 0.0, -0.5])}
    path = tmp_path / "water.json"
    path.write_text(json.dumps(spec))
    raw = run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path), output_dir=tmp_path / "out")
    store = Store(tmp_path / "data")
    refs = store_cb_files(store, "alice", "job_" + "0" * 32, "water", raw["files"])
    n = 6 + raw["liquid"]["n_fluid"]
    assert refs["stiffness"]["shape"] == [n, n] and refs["erd_stiffness"]["shape"] == [6 + n, 6 + n]
    meta = store.get_matrix(refs["dof_table"]["id"])
    assert meta["owner"] == "alice" and meta["kind"] == "dof_table" and meta["n_dof"] == n
    assert raw["liquid"]["alpha_about_erd_point"] == pytest.approx(-300.0 * G * 0.75, rel=1e-12)


def test_a_rerun_liquid_job_replaces_the_matrices_of_the_lost_run(tmp_path):
    """The worker stores a liquid job's matrices, then dies before its result is stored: the redelivered
    run (jobs.execute.execute) drops those matrices and stores its own, so none are orphaned."""
    from jobs.store import Store
    from jobs.execute import execute
    from jobs.stored import store_cb_files
    st = Store(tmp_path / "data")
    spec = {"type": "liquid", "name": "water", "liquid": dict(BOX, mesh=4)}
    rec = st.create_job("alice", parse_spec(spec).model_dump(mode="json"))
    path = tmp_path / "water.json"
    path.write_text(json.dumps(spec))
    raw = run_job(parse_spec(spec), local_resolver(tmp_path), output_dir=tmp_path / "lost")
    store_cb_files(st, "alice", rec["id"], "water", raw["files"])          # the lost run got this far
    assert sum(1 for _ in st.iter_matrices("alice")) == 3
    assert execute(st, rec["id"], max_attempts=3, heartbeat_seconds=60) == "succeeded"
    kept = {m["id"] for m in st.iter_matrices("alice")}
    result = st.get_result(rec["id"])
    assert kept == {v["id"] for v in result["matrices"].values()} and len(kept) == 3


def test_a_liquid_job_past_the_storage_limit_fails_and_leaves_nothing(tmp_path):
    from jobs.store import Store
    from jobs.execute import execute
    st = Store(tmp_path / "data")
    rec = st.create_job("alice", parse_spec(
        {"type": "liquid", "name": "water", "liquid": dict(BOX, mesh=4)}).model_dump(mode="json"))
    assert execute(st, rec["id"], max_attempts=3, heartbeat_seconds=60, max_stored_bytes=1000) == "failed"
    job = st.get_job(rec["id"])
    assert job["error"]["code"] == "invalid_input" and "stored-bytes limit of 1000" in job["error"]["message"]
    assert not list(st.iter_matrices("alice")) and not list(st.uploads.iterdir())


def test_a_cli_rerun_into_the_same_folder_leaves_no_file_of_the_earlier_run(tmp_path):
    """The first run also writes the ERD-form stiffness (erd_point); the second does not ask for it: the
    earlier file goes (from the folder's freefree file list), a file freefree did not write stays."""
    out = tmp_path / "box.liquid"
    spec_path = tmp_path / "box.json"
    spec_path.write_text(json.dumps({"type": "liquid", "name": "box",
                                     "liquid": dict(BOX, erd_point=[0.0, 0.0, -1.0])}))
    assert main(["run", str(spec_path), "-o", str(tmp_path / "r1.json")]) == 0
    first = set(p.name for p in out.iterdir())
    (out / "notes.txt").write_text("mine")
    spec_path.write_text(json.dumps({"type": "liquid", "name": "box", "liquid": BOX}))
    assert main(["run", str(spec_path), "-o", str(tmp_path / "r2.json")]) == 0
    second = set(p.name for p in out.iterdir())
    written = set(json.loads((out / "freefree-files.json").read_text())["files"])
    assert len(first - second) >= 1 and second == written | {"freefree-files.json", "notes.txt"}, (first, second)
    refs = json.loads((tmp_path / "r2.json").read_text())["substructure_spec"]
    assert all((tmp_path / v["path"]).is_file() for k, v in refs.items() if isinstance(v, dict) and "path" in v)


def test_a_liquid_reduced_by_craig_bampton_keeps_its_mode_types(tmp_path):
    """The liquid on a beam as a substructure reduced in the job, its wet DOF the boundary and its free
    surface the interior (the fixed-interface modes are the clamped tank's sloshing modes): with every
    interior mode kept the reduction is exact, so frequencies, fluid kinetic-energy fractions and mode types
    equal those of the unreduced assembly; truncated, the lowest sloshing modes converge from above."""
    nodes = np.column_stack([np.zeros(9), np.zeros(9), np.linspace(0.0, 8.0, 9)])
    beam = beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.05, Iy=0.02, Iz=0.02, J=0.04, mass_per_length=120.0,
                  first_grid=1)
    entry = write_structure(tmp_path, "beam", beam)
    lox = run_stored(tmp_path, {"type": "liquid", "name": "lox", "liquid": {
        "shape": "cylinder", "dims": [1.0, 3.0], "fill_height": 2.0, "density": 1140.0, "gravity": 4.5 * G,
        "on_beam": {"dof_table": entry["dof_table"], "z_bottom": 2.0}}}, "lox")["substructure_spec"]
    table = read_dof_table(tmp_path / lox["dof_table"]["path"])
    fluid = {tuple(d) for d in lox["fluid_set"]}
    wet = [[int(g), int(c)] for g, c in zip(table.grid, table.component) if (g, c) not in fluid]
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6],
           "cset": [[1, 1], [1, 2], [1, 3], [1, 6], [9, 1], [9, 2]]}

    rigid_mass, uncontrolled = [], []

    def modes(sub, n_modes=beam.dofs.size + len(fluid) - 6):
        path = tmp_path / "job.json"
        path.write_text(json.dumps({"substructures": [entry, sub], "erd": erd,
                                    "eigen": {"n_modes": n_modes, "method": "dense"},
                                    "cases": [{"name": "controlled", "control": True},
                                              {"name": "free", "control": False}]}))
        result = run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path))
        rigid_mass.append(result["rigid_body_mass"])
        uncontrolled.append(result["cases"][1]["modes"])
        return result["cases"][0]["modes"]

    full = modes(lox)
    exact = modes(dict(lox, reduce={"boundary": wet, "n_modes": len(fluid)}))
    np.testing.assert_allclose(rigid_mass[1]["matrix"], rigid_mass[0]["matrix"], rtol=1e-9, atol=1e-9)
    # uncontrolled too, the pendulum modes (negative eigenvalues) included
    np.testing.assert_allclose([m["eigenvalue"] for m in uncontrolled[1]], [m["eigenvalue"] for m in uncontrolled[0]],
                               rtol=1e-7, atol=1e-6)
    assert sum(m["type"] == "unstable" for m in uncontrolled[0]) >= 1
    np.testing.assert_allclose([m["frequency_hz"] for m in exact[6:]], [m["frequency_hz"] for m in full[6:]],
                               rtol=1e-7)
    np.testing.assert_allclose([m["fluid_energy_fraction"] for m in exact[6:]],
                               [m["fluid_energy_fraction"] for m in full[6:]], atol=1e-8)
    assert [m["type"] for m in exact] == [m["type"] for m in full]
    types = [m["type"] for m in full]
    assert "fluid" in types and "structural" in types
    slosh_full = np.array([m["frequency_hz"] for m in full if m["type"] == "fluid"][:3])
    errors = []
    for kept in (4, 16):                      # truncated: the lowest sloshing modes converge from above
        red = modes(dict(lox, reduce={"boundary": wet, "n_modes": kept}), 20)
        slosh = np.array([m["frequency_hz"] for m in red if m["type"] == "fluid"][:3])
        errors.append(np.max(slosh / slosh_full - 1))
        assert np.all(slosh >= slosh_full * (1 - 1e-9))
    assert errors[1] < 0.3 * errors[0] and errors[0] < 5e-3, errors
    with pytest.raises(ValueError, match="uploaded CB model does not have"):
        parse_spec({"substructures": [entry, dict(lox, form="cb", n_boundary=len(wet))], "erd": erd})


def test_a_flexible_tank_with_its_erd_form_term_reduced_by_craig_bampton_is_exact_with_all_modes(tmp_path):
    """The box tank's liquid (coupling 3, with its ERD-form stiffness) reduced in the job, and stored by a
    reduce job and used as a CB model: with every interior mode kept both equal the unreduced builder's
    modes, K_rr keeps -m g h, the rigid-body mass and effective masses are the unreduced ones, and the types
    follow the fluid blocks through the reduction."""
    from freefree.builders.box_tank import A, B, FILL, HEIGHT, RHO_WATER, flexible_box_tank
    tank = flexible_box_tank(n=4)
    walls = write_structure(tmp_path, "walls", tank.structure)
    liquid = {"shape": "box", "dims": [A, B, HEIGHT], "fill_height": FILL, "density": RHO_WATER, "gravity": G,
              "mesh": 4, "first_grid": 100001, "on_wall_mesh": {"dof_table": walls["dof_table"]},
              "erd_point": [0.0, 0.0, 0.0]}
    water = run_stored(tmp_path, {"type": "liquid", "name": "water", "liquid": liquid}, "water")["substructure_spec"]
    table = read_dof_table(tmp_path / water["dof_table"]["path"])
    fluid = {tuple(d) for d in water["fluid_set"]}
    wet = [[int(g), int(c)] for g, c in zip(table.grid, table.component) if (g, c) not in fluid]
    reduce = {"boundary": wet, "n_modes": len(fluid)}
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6], "cset": [list(d) for d in tank.erd.cset]}
    cases = [{"name": "free", "control": False}, {"name": "control", "control": True}]

    def run(subs, name):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"substructures": subs, "erd": erd, "eigen": {"n_modes": 30}, "cases": cases}))
        return run_job(parse_spec_json(path.read_text()), local_resolver(tmp_path))

    in_job = run([walls, dict(water, reduce=reduce)], "in_job")
    cb = run_stored(tmp_path, {"type": "reduce", "name": "water_cb",
                               "substructures": [dict(water, reduce=reduce)]}, "water_cb")["substructure_spec"]
    assert cb["form"] == "cb" and "erd_stiffness" in cb and cb["erd_point"] == [0.0, 0.0, 0.0]
    assert {"modal_rigid", "fluid_block", "structure_block"} <= set(cb) and "fluid_set" not in cb
    stored = run([walls, cb], "stored")
    em = prepare(tank.model, tank.erd)
    rbm = em.rigid_body_mass.to_dict()
    for result in (in_job, stored):
        for case, control in zip(result["cases"], (False, True)):
            ref = analyse_case(em, CaseSpec(case["name"], [], control), EigenSettings(30))
            # every mode, the two pendulum modes (negative eigenvalues) and the rigid ones included
            np.testing.assert_allclose([m["eigenvalue"] for m in case["modes"]], [m["eigenvalue"] for m in ref["modes"]],
                                       rtol=1e-7, atol=1e-6)
            # typed through the fluid blocks: reduced in the job, or stored by the reduce job
            assert [m["type"] for m in case["modes"]] == [m["type"] for m in ref["modes"]]
        # the modal coordinates of the reduced liquid move with the rigid motions (X_q, freefree.cb): the
        # free surface turns with the tank, so K_rr is the published -m g h, and the rigid-body mass, c.g.
        # and inertia are those of the whole tank
        krr = np.array(result["cases"][1]["control"]["krr_before"])
        np.testing.assert_allclose([krr[3, 3], krr[4, 4]], -7.848, rtol=1e-7)
        got = result["rigid_body_mass"]
        for key in ("mass", "cg"):
            np.testing.assert_allclose(got[key], rbm[key], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got["matrix"], rbm["matrix"], rtol=1e-8, atol=1e-10)   # 6 x 6 X'MX
        # effective masses about the ERD point equal the unreduced ones, mode by mode (x + y and rx + ry: the
        # square tank's x and y modes are degenerate pairs whose vectors may mix the two planes)
        ref = analyse_case(em, CaseSpec("control", [], True), EigenSettings(30))
        lateral = lambda m: [m["effective_mass"]["1"] + m["effective_mass"]["2"],      # noqa: E731
                             m["effective_mass"]["4"] + m["effective_mass"]["5"], m["effective_mass"]["3"]]
        for m, r in zip(result["cases"][1]["modes"][6:16], ref["modes"][6:16]):
            np.testing.assert_allclose(lateral(m), lateral(r), rtol=1e-6, atol=1e-9)
    ref = analyse_case(em, CaseSpec("control", [], True), EigenSettings(30))
    assert [m["type"] for m in in_job["cases"][1]["modes"]] == [m["type"] for m in ref["modes"]]
    np.testing.assert_allclose([m["fluid_energy_fraction"] for m in in_job["cases"][1]["modes"][6:]],
                               [m["fluid_energy_fraction"] for m in ref["modes"][6:]], atol=1e-7)


def test_an_erd_form_term_on_interior_dof_of_a_reduction_reduces_with_its_part():
    """The whole flexible tank as one part reduced to its bottom rim: its ERD-form term acts on wall DOF that
    become interior; with the missed rigid motions in the modal basis T [X_b; X_q] = X, so K_rr (-m g h) and
    the rigid-body mass stay exact when truncated, and every eigenvalue equals the unreduced one with all
    modes kept."""
    from freefree.builders.box_tank import flexible_box_tank
    from freefree.substructures import ReduceSettings, SubstructureInput, assemble_system
    tank = flexible_box_tank(n=2)
    m = tank.model
    ref = prepare(m, tank.erd)

    def reduced(n_modes):
        sub = SubstructureInput("tank", m.dofs, m.stiffness, m.mass, fluid_set=m.fluid_set, n_erd=6,
                                reduce=ReduceSettings(boundary=list(tank.erd.cset), n_modes=n_modes),
                                erd_stiffness=m.erd_stiffness)
        return prepare(assemble_system([sub]).model, tank.erd)
    few = reduced(4)
    np.testing.assert_allclose(few.stiffness([])[0].rr, ref.stiffness([])[0].rr, atol=1e-6)
    np.testing.assert_allclose(few.rigid_body_mass.matrix, ref.rigid_body_mass.matrix, rtol=1e-9, atol=1e-12)
    every = reduced(None)
    for control in (False, True):
        a = analyse_case(every, CaseSpec("c", [], control), EigenSettings(12))["modes"]
        b = analyse_case(ref, CaseSpec("c", [], control), EigenSettings(12))["modes"]
        np.testing.assert_allclose([x["eigenvalue"] for x in a], [x["eigenvalue"] for x in b], rtol=1e-6, atol=1e-5)


def test_a_failed_cli_rerun_leaves_the_earlier_files_and_none_of_its_own(tmp_path, capsys):
    out = tmp_path / "box.liquid"
    spec_path = tmp_path / "box.json"
    spec_path.write_text(json.dumps({"type": "liquid", "name": "box", "liquid": BOX}))
    assert main(["run", str(spec_path), "-o", str(tmp_path / "r1.json")]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    broken = dict(BOX, on_grid=None, on_wall_mesh={"dof_table": {"path": "nowhere/dofs.csv"}}, erd_point=[0, 0, 0])
    spec_path.write_text(json.dumps({"type": "liquid", "name": "box",
                                     "liquid": {k: v for k, v in broken.items() if v is not None}}))
    assert main(["run", str(spec_path), "-o", str(tmp_path / "r2.json")]) != 0
    assert "nowhere/dofs.csv" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.json", "box.liquid", "r1.json"]
