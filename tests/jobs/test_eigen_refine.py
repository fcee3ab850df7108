"""``eigen.refine`` in a job spec: a follower case's uncertain modes refined by default (the record in the
case's solver block), the solver's own pairs kept when it is false, and the two within the bound the
refinement reports."""
import json

import numpy as np

from freefree.builders.beam2d import planar_beam
from freefree.formats.matrices import write_dof_table, write_mtx
from jobs.inputs import local_resolver
from jobs.runners import run_job
from schemas.spec import parse_spec_json

N_ELEMENTS = 600


def follower_beam_spec(folder, refine=None) -> str:
    """The planar beam of docs/method.md section 8 under a follower compression, 1,202 DOF, in files."""
    b = planar_beam(n_elements=N_ELEMENTS, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    write_dof_table(folder / "dofs.csv", b.dofs)
    for name, A in (("M", b.mass), ("K", b.stiffness), ("KG", b.geometric_stiffness["follower"]),
                    ("KCOR", b.follower_correction)):
        write_mtx(folder / f"{name}.mtx", A)
    eigen = {"n_modes": 10, "method": "lanczos", **({} if refine is None else {"refine": refine})}
    return json.dumps({
        "name": "follower beam",
        "model": {"dof_table": {"path": "dofs.csv"}, "mass": {"path": "M.mtx"}, "stiffness": {"path": "K.mtx"},
                  "geometric_stiffness": {"follower": {"path": "KG.mtx"}},
                  "follower_correction": {"path": "KCOR.mtx"}},
        "erd": {"point": [0, 0, 0], "components": [2, 6], "cset": [[1, 2], [N_ELEMENTS + 1, 2]]},
        "control": {"enabled": True, "method": "force"},
        "eigen": eigen,
        "cases": [{"name": "follower", "prestress": ["follower", "follower_correction"]},
                  {"name": "unloaded", "prestress": []}],
    })


def run(folder, refine=None) -> dict:
    return run_job(parse_spec_json(follower_beam_spec(folder, refine)), local_resolver(folder))


def eigenvalues(case: dict) -> np.ndarray:
    return np.array([m["eigenvalue"] for m in case["modes"]])


def test_refinement_by_default_and_off_when_the_spec_says_so(tmp_path):
    on, off = run(tmp_path), run(tmp_path, refine=False)
    assert on["provenance"]["spec"]["eigen"]["refine"] is True
    assert off["provenance"]["spec"]["eigen"]["refine"] is False
    rec = on["cases"][0]["solver"]["refinement"]
    assert rec["refined"] >= 1 and rec["largest_bound"] > rec["threshold"]
    assert off["cases"][0]["solver"]["refinement"] == {"off": True}
    assert "refinement" not in on["cases"][1]["solver"]            # a symmetric case has nothing to refine
    lam_on, lam_off = eigenvalues(on["cases"][0])[2:], eigenvalues(off["cases"][0])[2:]   # elastic modes
    change = np.abs(lam_on - lam_off) / np.abs(lam_on)
    assert change.max() <= 100 * rec["largest_bound"] and change.max() > 0
    np.testing.assert_array_equal(eigenvalues(on["cases"][1]), eigenvalues(off["cases"][1]))
