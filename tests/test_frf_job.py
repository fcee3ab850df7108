"""Frequency response through the job code path (spec -> pipeline -> result), and its bad-input answers."""
import json
import re

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from cli.main import main
from cli.validate import write_beam_example
from schemas.spec import parse_spec_json
from jobs.inputs import local_resolver
from jobs.runners import run_job

FRF = {"frequencies": {"start": 5.0, "stop": 250.0, "count": 300},
       "damping": {"structural": 0.02}, "method": "modal", "residual_vectors": False,
       "excitation": [{"dof": [11, 2], "amplitude": 2.0, "phase_deg": 30.0}],
       "outputs": [{"name": "tip_acc", "dof": [11, 2], "quantity": "acceleration", "unit": "m/s^2"},
                   {"name": "mid_disp", "dof": [6, 2], "quantity": "displacement"}]}


def beam_spec(tmp_path, frf=None, n_modes=22):
    path = write_beam_example(tmp_path)
    spec = json.loads(path.read_text())
    spec["eigen"] = {"n_modes": n_modes}
    spec["frf"] = json.loads(json.dumps(frf or FRF))
    path.write_text(json.dumps(spec))
    return path, spec


def run(path):
    return run_job(parse_spec_json(path.read_text()), local_resolver(path.parent))


def test_modal_with_all_modes_equals_direct_through_the_job(tmp_path):
    """Structural damping g is proportional to K: all-mode superposition and the direct solve agree."""
    path, spec = beam_spec(tmp_path)
    modal = run(path)
    spec["frf"]["method"] = "direct"
    path.write_text(json.dumps(spec))
    direct = run(path)
    for cm, cd in zip(modal["cases"], direct["cases"]):
        for om, od in zip(cm["frf"]["outputs"], cd["frf"]["outputs"]):
            zm = np.array(om["real"]) + 1j * np.array(om["imag"])
            zd = np.array(od["real"]) + 1j * np.array(od["imag"])
            np.testing.assert_allclose(zm, zd, rtol=1e-8, atol=1e-10 * np.abs(zd).max())
        assert cm["frf"]["method"] == "modal" and cd["frf"]["method"] == "direct"


def test_result_has_curves_comparison_and_dead_load_lowers_the_first_resonance(tmp_path):
    frf = dict(FRF, frequencies={"start": 5.0, "stop": 250.0, "count": 300, "clustered": True})
    path, _ = beam_spec(tmp_path, frf)
    result = run(path)
    case = result["cases"][0]["frf"]
    assert len(case["frequency_hz"]) > 300 and case["modes_used"] == 22      # clustered points added
    curve = case["outputs"][0]
    assert set(curve) >= {"name", "quantity", "real", "imag", "magnitude", "phase_deg", "peak"}
    comp = result["comparison"]
    assert comp["reference_case"] == "unloaded"
    tip = comp["outputs"][0]
    dead = next(r for r in tip["cases"] if r["case"] == "dead-controlled")
    first = dead["resonances"][0]
    assert first["reference_hz"] == pytest.approx(35.61, abs=0.5) and first["frequency_hz"] < first["reference_hz"]
    # the frequency change is the eigen change: 31.88 / 35.61 - 1
    assert first["frequency_change_percent"] == pytest.approx((31.8775 / 35.6094 - 1) * 100, abs=0.05)


def test_low_frequency_acceleration_tends_to_the_rigid_body_mass_line(tmp_path):
    """Force F at the tip of a free-free beam: a -> X (X'MX)^-1 X'F (rigid translation + rotation)."""
    frf = dict(FRF, frequencies={"values": [0.01]}, damping={"modal": 0.01}, residual_vectors=True,
               excitation=[{"dof": [11, 2], "amplitude": 1.0}],
               outputs=[{"name": "root", "dof": [1, 2]}, {"name": "tip", "dof": [11, 2]}])
    path, _ = beam_spec(tmp_path, frf, n_modes=4)
    unloaded = run(path)["cases"][0]["frf"]["outputs"]
    m, l = 10.0, 1.0
    rbm = np.array([[m, m * l / 2], [m * l / 2, m * l**2 / 3]])
    X = np.array([[1.0, 0.0], [1.0, l]])          # rows: root y, tip y
    a = X @ np.linalg.solve(rbm, X.T @ np.array([0.0, 1.0]))
    assert unloaded[0]["real"][0] == pytest.approx(a[0], rel=1e-4)   # -2/m: the root moves the other way
    assert unloaded[1]["real"][0] == pytest.approx(a[1], rel=1e-4)   # 4/m


def cli_error(path, capsys):
    code = main(["run", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize("edit,message", [
    (lambda f, d: f["outputs"].append({"name": "x", "dof": [99, 2]}), r"frf.outputs\[x\].dof: grid 99 is not in the DOF table"),
    (lambda f, d: f.update(damping={"modal": -0.01}), r"spec frf.damping.modal: Input should be greater than or equal to 0"),
    (lambda f, d: f.update(frequencies={"values": []}), r"values is empty"),
    (lambda f, d: f.update(frequencies={"start": 1.0, "stop": 2.0, "count": 20000}), r"20000 .*points|more than"),
    (lambda f, d: f["excitation"].__setitem__(0, {"dof": [11, 3]}), r"frf.excitation\[0\].dof: grid 11 component 3"),
], ids=["output-dof", "negative-damping", "empty-grid", "too-many-points", "excitation-dof"])
def test_bad_frf_spec_parts(tmp_path, capsys, edit, message):
    path, spec = beam_spec(tmp_path)
    edit(spec["frf"], tmp_path)
    path.write_text(json.dumps(spec))
    assert re.search(message, cli_error(path, capsys))


def test_otm_with_the_wrong_column_count(tmp_path, capsys):
    path, spec = beam_spec(tmp_path)
    scipy.io.mmwrite(str(tmp_path / "beam" / "otm.mtx"), sp.coo_matrix(np.ones((2, 21))))
    spec["frf"]["outputs"].append({"name": "iface", "otm": {"path": "beam/otm.mtx"}})
    path.write_text(json.dumps(spec))
    assert re.search(r"frf.outputs\[iface\].otm: .* must have 22 columns .*got shape \(2, 21\)", cli_error(path, capsys))


def test_otm_output_equals_the_dof_output_it_selects(tmp_path):
    path, spec = beam_spec(tmp_path)
    otm = np.zeros((1, 22))
    otm[0, 20] = 3.0                                   # 3 x tip translation (grid 11 comp 2 is row 21)
    np.save(tmp_path / "beam" / "otm.npy", otm)
    spec["frf"]["outputs"].append({"name": "three_tip", "otm": {"path": "beam/otm.npy"}, "quantity": "acceleration"})
    path.write_text(json.dumps(spec))
    out = run(path)["cases"][0]["frf"]["outputs"]
    np.testing.assert_allclose(np.array(out[2]["magnitude"]), 3 * np.array(out[0]["magnitude"]), rtol=1e-12)


def test_cli_writes_plots(tmp_path, capsys):
    path, _ = beam_spec(tmp_path)
    assert main(["run", str(path), "-o", str(tmp_path / "r.json"), "--plots", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    assert "FRF tip_acc (acceleration): resonances vs unloaded" in out
    svg = (tmp_path / "plots" / "tip_acc.svg").read_text()
    assert svg.startswith("<svg") and "dead-controlled" in svg


def test_direct_frf_in_chunks_joins_to_the_single_run_exactly(tmp_path):
    from jobs.runners import join_chunks, to_json_ready
    frf = dict(FRF, method="direct", chunks=3)
    path, _ = beam_spec(tmp_path, frf, n_modes=8)
    spec = parse_spec_json(path.read_text())
    single = to_json_ready(run_job(spec, local_resolver(path.parent)))
    parts = [to_json_ready(run_job(spec, local_resolver(path.parent), frf_chunk=(i, 3))) for i in (2, 0, 1)]
    assert [len(p["cases"][0]["frf"]["frequency_hz"]) for p in parts] == [100, 100, 100]
    joined = join_chunks(parts)
    for cs, cj in zip(single["cases"], joined["cases"]):
        assert cs["frf"]["frequency_hz"] == cj["frf"]["frequency_hz"]
        for os_, oj in zip(cs["frf"]["outputs"], cj["frf"]["outputs"]):
            assert os_["real"] == oj["real"] and os_["imag"] == oj["imag"] and os_["peaks"] == oj["peaks"]
    assert joined["comparison"] == single["comparison"]
    assert "partial" not in joined and joined["cases"][0]["frf"]["solver"]["chunks"] == 3


def test_chunks_need_the_direct_method(tmp_path, capsys):
    path, spec = beam_spec(tmp_path, dict(FRF, chunks=2))
    assert "chunks > 1 splits a direct solve" in cli_error(path, capsys)
