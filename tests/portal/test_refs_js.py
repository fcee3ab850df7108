"""The portal's reference matching and 422 field location (js/refs.js, no DOM), run in Node where it is
installed."""
from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from service.portal import STATIC

NODE = shutil.which("node")

SCRIPT = r"""
import { references, matchUpload, errorFields } from '%s';
const [specArg, uploadsArg, pathsArg, errorsArg] = process.argv.slice(-4);
const spec = JSON.parse(specArg);
const uploads = JSON.parse(uploadsArg);
const paths = JSON.parse(pathsArg);
const refs = references(spec).map((r) => ({ ...r.paths, match: matchUpload(r.ref, r.paths.named, uploads, (id) => paths[id]) }));
const errors = JSON.parse(errorsArg).map(errorFields);
console.log(JSON.stringify({ refs, errors }));
"""


def run(spec, uploads, paths, errors):
    if NODE is None:
        pytest.skip("node is not installed")
    code = SCRIPT % (STATIC / "js" / "refs.js").as_uri()
    out = subprocess.run([NODE, "--input-type=module", "-e", code, json.dumps(spec), json.dumps(uploads),
                          json.dumps(paths), json.dumps(errors)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def mat(id_, name, fmt, kind="matrix"):
    return {"id": id_, "name": name, "format": fmt, "kind": kind, "shape": [22, 22]}


def test_references_are_matched_to_uploads_and_422s_to_fields():
    spec = {"model": {"dof_table": {"path": "beam/dofs.csv"}, "mass": {"path": "beam/M.mtx"},
                      "geometric_stiffness": {"dead": {"path": "beam/KG.mtx"}}},
            "substructures": [{"name": "vehicle", "mass": {"path": "vehicle/mass.npz"}},
                              {"name": "payload", "mass": {"path": "payload/mass.npz"}}],
            "frf": {"outputs": [{"name": "x", "otm": {"id": "mat_given"}}]}}
    uploads = [mat("m_pay", "mass", "npz"), mat("m_veh", "mass", "npz"), mat("m_M2", "M", "mtx"),
               mat("m_M1", "M", "mtx"), mat("m_dofs", "dofs", "csv", "dof_table"), mat("m_KG", "KG", "npz")]
    paths = {"m_pay": "launcher/payload/mass.npz", "m_veh": "launcher/vehicle/mass.npz", "m_M1": "M.mtx"}
    errors = [{"message": "substructures[vehicle].mass: no uploaded matrix with id 'x'"},
              {"message": "erd.cset: grid 77 is not in the DOF table"},
              {"message": "cases.0.name: Field required", "details": [{"loc": ["body", "cases", 0, "name"]}]}]
    out = run(spec, uploads, paths, errors)
    by = {r["named"]: r for r in out["refs"]}
    assert by["model.dof_table"]["match"]["id"] == "m_dofs"                  # a CSV slot takes a DOF table
    assert by["model.mass"]["match"]["id"] == "m_M1"                         # uploaded as M.mtx beats the name
    assert by["model.geometric_stiffness.dead"]["match"] is None             # KG.npz is not KG.mtx
    assert by["substructures[vehicle].mass"]["match"]["id"] == "m_veh"       # by the folder it came from
    assert by["substructures[payload].mass"]["match"]["id"] == "m_pay"
    assert by["substructures[vehicle].mass"]["index"] == "substructures.0.mass"
    assert by["frf.outputs[x].otm"]["match"] is None                         # an id stays as given
    e = out["errors"]
    assert e[0]["named"] == ["substructures[vehicle].mass", "substructures[vehicle]", "substructures"]
    assert e[1]["named"][0] == "erd.cset"
    assert e[2]["index"] == ["cases.0.name", "cases.0", "cases"]
