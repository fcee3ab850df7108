"""Substructure jobs over HTTP with a real worker: the reduce-and-check job stores a CB model as new
matrices, a later launcher job references them, and bad substructure parts get a 422 (issue 6)."""
from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from freefree_client import _slot
from cli.examples import write_launcher_job
from schemas.spec import parse_spec
from tests.service.conftest import wait_job
from tests.service.test_api import local_result, upload

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]


def upload_refs(client, spec_path) -> dict:
    """Upload every file the CLI spec references; return the spec with ids."""
    spec = json.loads(spec_path.read_text())
    done = {}
    for key in parse_spec(spec).references():
        holder, field = _slot(spec, key)
        path = spec_path.parent / holder[field]["path"]
        if path not in done:
            r = upload(client, path)
            assert r.status_code == 201, r.text
            done[path] = r.json()["matrices"][0]["id"]
        holder[field] = {"id": done[path]}
    return spec


@pytest.fixture(scope="module")
def launcher(tmp_path_factory):
    folder = tmp_path_factory.mktemp("launcher_api")
    return write_launcher_job(folder)


def test_reduce_job_stores_the_cb_model_and_a_launcher_job_uses_it(make_client, redis_worker, launcher):
    c = make_client()
    reduce = upload_refs(c, launcher["reduce"])
    r = c.post("/v1/jobs", json=reduce)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded", job
    red = c.get(f"/v1/jobs/{job['id']}/result").json()
    assert red["type"] == "reduce" and red["check"]["ok"], red["check"]["messages"]
    assert red["check"]["free_free"]["max_rigid_frequency_hz"] < 1e-4
    for key in ("dof_table", "mass", "stiffness", "geometric_stiffness.dead", "damping"):
        meta = c.get(f"/v1/matrices/{red['matrices'][key]['id']}")
        assert meta.status_code == 200, (key, meta.text)
    n = red["n_boundary"] + red["cb"]["n_modes"] + red["cb"]["n_residual"]
    assert c.get(f"/v1/matrices/{red['matrices']['stiffness']['id']}").json()["shape"] == [n, n]
    # the launcher analysis with the stored CB payload (form cb) equals the local run that reduces in-job
    analysis = upload_refs(c, launcher["analysis"])
    # the stored CB payload carries its 1 % modal damping, used only with frf.damping.viscous: this analysis damps
    # the system modes instead (as the local run does)
    analysis["substructures"][1] = {k: v for k, v in red["substructure_spec"].items() if k != "damping"}
    analysis["frf"]["frequencies"] = {"start": 1.0, "stop": 54.0, "count": 60}
    # an interior payload DOF, recovered through the stored CB model's dtm (accepted at submission)
    inside = {"name": "payload_mid_x", "substructure_dof": {"substructure": "payload", "dof": [503, 1]}}
    analysis["frf"]["outputs"].append(inside)
    r = c.post("/v1/jobs", json=analysis)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=150)
    assert job["status"] == "succeeded", job
    remote = c.get(f"/v1/jobs/{job['id']}/result").json()
    local_spec = json.loads(launcher["analysis"].read_text())
    local_spec["frf"]["frequencies"] = analysis["frf"]["frequencies"]
    local_spec["frf"]["outputs"].append(inside)
    local_path = launcher["analysis"].with_name("launcher_coarse.json")
    local_path.write_text(json.dumps(local_spec))
    local = local_result(local_path)
    for cr, cl in zip(remote["cases"], local["cases"]):
        np.testing.assert_allclose([m["frequency_hz"] for m in cr["modes"]], [m["frequency_hz"] for m in cl["modes"]],
                                   rtol=1e-8, atol=1e-7)
        for orr, ol in zip(cr["frf"]["outputs"], cl["frf"]["outputs"]):
            np.testing.assert_allclose(orr["magnitude"], ol["magnitude"], rtol=1e-6)
    assert remote["substructures"]["payload"]["form"] == "cb"


def test_bad_substructure_parts_get_422(make_client, launcher):
    c = make_client()
    spec = upload_refs(c, launcher["analysis"])

    def answer(mutate):
        body = copy.deepcopy(spec)
        mutate(body)
        return c.post("/v1/jobs", json=body)

    r = answer(lambda s: s["substructures"][1]["reduce"]["boundary"].append([777, 1]))
    assert r.status_code == 422 and "substructures[payload].reduce.boundary" in r.json()["message"] \
        and "777" in r.json()["message"], r.text
    r = answer(lambda s: s["substructures"][0].update(stiffness=s["substructures"][1]["stiffness"]))
    assert r.status_code == 422 and "substructures[vehicle].stiffness" in r.json()["message"], r.text
    r = answer(lambda s: s["erd"]["cset"].append([888, 1]))
    assert r.status_code == 422 and "erd.cset" in r.json()["message"] and "888" in r.json()["message"], r.text
    # grid 502 is inside the payload, which the job reduces: not a DOF of the system
    r = answer(lambda s: s["erd"]["cset"].append([502, 1]))
    assert r.status_code == 422 and "not a DOF of the assembled system" in r.json()["message"], r.text
    r = answer(lambda s: s["frf"]["outputs"].append({"name": "x", "substructure_dof": {"substructure": "payload",
                                                                                       "dof": [999, 1]}}))
    assert r.status_code == 422 and "substructure_dof" in r.json()["message"], r.text
    r = answer(lambda s: s["frf"]["outputs"][0]["interface_force"].update(substructure="vehicle"))
    assert r.status_code == 422 and "not a CB model" in r.text, r.text
    r = answer(lambda s: s["substructures"][1].update(dof_table=s["substructures"][1]["mass"]))
    assert r.status_code == 422 and "not a CSV DOF table" in r.json()["message"], r.text


def test_cli_submit_runs_the_reduce_job_on_the_embedded_server(serve_embedded, launcher, tmp_path):
    out = tmp_path / "reduce.json"
    p = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(launcher["reduce"]), "--server",
                        serve_embedded["url"], "-o", str(out)], capture_output=True, text=True, timeout=150)
    assert p.returncode == 0, p.stderr
    result = json.loads(out.read_text())
    assert result["check"]["ok"] and result["substructure_spec"]["form"] == "cb"
    assert result["substructure_spec"]["stiffness"]["id"].startswith("mat_")
    assert "checks ok" in p.stdout


def test_liquid_job_stores_the_liquid_and_a_later_job_assembles_it(make_client, redis_worker, tmp_path):
    from freefree.builders.beam3d import beam3d
    from tests.test_liquid_job import G, write_structure
    nodes = np.column_stack([np.zeros(9), np.zeros(9), np.linspace(0.0, 8.0, 9)])
    beam = beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.05, Iy=0.02, Iz=0.02, J=0.04, mass_per_length=120.0)
    entry = write_structure(tmp_path, "beam", beam)
    liquid = {"shape": "cylinder", "dims": [1.0, 3.0], "fill_height": 2.0, "density": 1140.0, "gravity": 4.5 * G,
              "on_beam": {"dof_table": entry["dof_table"], "z_bottom": 2.0}}
    erd = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6],
           "cset": [[1, 1], [1, 2], [1, 3], [1, 6], [9, 1], [9, 2]]}
    analysis = {"substructures": [entry], "erd": erd, "eigen": {"n_modes": 24, "method": "dense"},
                "cases": [{"name": "K", "prestress": [], "control": False},
                          {"name": "K, control", "prestress": [], "control": True}]}
    spec_path = tmp_path / "analysis.json"
    (tmp_path / "liquid.json").write_text(json.dumps({"type": "liquid", "name": "LOX", "liquid": liquid}))
    c = make_client()
    spec_path.write_text(json.dumps(analysis))
    body = upload_refs(c, spec_path)                    # the beam's files
    liquid["on_beam"]["dof_table"] = body["substructures"][0]["dof_table"]
    r = c.post("/v1/jobs", json={"type": "liquid", "name": "LOX", "liquid": liquid})
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded", job
    stored = c.get(f"/v1/jobs/{job['id']}/result").json()
    assert stored["liquid"]["alpha"] < 0 and stored["substructure_spec"]["mass"]["id"].startswith("mat_")
    body["substructures"].append(stored["substructure_spec"])
    r = c.post("/v1/jobs", json=body)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded", job
    remote = c.get(f"/v1/jobs/{job['id']}/result").json()
    # the same through the CLI path with files
    local_liquid = tmp_path / "liquid.json"
    assert subprocess.run([sys.executable, "-m", "cli.main", "run", str(local_liquid), "-o", str(tmp_path / "l.json")],
                          capture_output=True, timeout=120).returncode == 0
    analysis["substructures"].append(json.loads((tmp_path / "l.json").read_text())["substructure_spec"])
    spec_path.write_text(json.dumps(analysis))
    local = local_result(spec_path)
    for cr, cl in zip(remote["cases"], local["cases"]):
        np.testing.assert_allclose([m["eigenvalue"] for m in cr["modes"]], [m["eigenvalue"] for m in cl["modes"]],
                                   rtol=1e-9, atol=1e-9)
    assert sum(m["type"] == "unstable" for m in remote["cases"][0]["modes"]) == 2
    assert any(m["type"] == "fluid" for m in remote["cases"][1]["modes"])
    # a fill level above the tank is a 422 at submission
    bad = {"type": "liquid", "name": "x", "liquid": dict(liquid, fill_height=5.0)}
    r = c.post("/v1/jobs", json=bad)
    assert r.status_code == 422 and "fill_height" in r.text, r.text
