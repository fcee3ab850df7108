"""`freefree run` end to end and its answers to bad input: one line, exit 2, no traceback."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from cli.main import main
from cli.validate import write_beam_example


@pytest.fixture
def beam_dir(tmp_path):
    spec = write_beam_example(tmp_path)
    return tmp_path, spec


def run_cli(spec_path, capsys, out=None):
    argv = ["run", str(spec_path)] + (["-o", str(out)] if out else [])
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_run_writes_the_result(beam_dir, capsys):
    folder, spec = beam_dir
    out = folder / "result.json"
    code, stdout, _ = run_cli(spec, capsys, out)
    assert code == 0
    result = json.loads(out.read_text())
    names = [c["name"] for c in result["cases"]]
    assert names == ["unloaded", "dead", "dead-controlled"]
    controlled = result["cases"][2]
    assert controlled["control"]["moment_stiffness"][1][1] == pytest.approx(2000.0, rel=1e-9)
    assert [round(m["frequency_hz"], 2) for m in controlled["modes"]][2:4] == [31.88, 95.75]


def test_console_script_exits_zero_from_a_subprocess(beam_dir):
    folder, spec = beam_dir
    p = subprocess.run([sys.executable, "-m", "cli.main", "run", str(spec), "-o", str(folder / "r.json")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "dead-controlled" in p.stdout


def mutate(folder: Path, spec: Path, edit):
    data = json.loads(spec.read_text())
    edit(data, folder)
    spec.write_text(json.dumps(data))
    return spec


def write(folder, name, A):
    scipy.io.mmwrite(str(folder / "beam" / name), sp.coo_matrix(A))
    return f"beam/{name}"


def case_nonsquare(d, f):
    d["model"]["mass"]["path"] = write(f, "bad.mtx", np.ones((22, 21)))


def case_mismatch(d, f):
    d["model"]["stiffness"]["path"] = write(f, "bad.mtx", np.eye(20))


def case_nan(d, f):
    A = scipy.io.mmread(str(f / "beam" / "K.mtx")).toarray()
    A[3, 3] = np.nan
    np.save(f / "beam" / "K.npy", A)
    d["model"]["stiffness"]["path"] = "beam/K.npy"


def case_mass_not_psd(d, f):
    A = scipy.io.mmread(str(f / "beam" / "M.mtx")).toarray()
    A[0, 0] = -1.0
    d["model"]["mass"]["path"] = write(f, "bad.mtx", A)


def case_mass_asymmetric(d, f):
    A = scipy.io.mmread(str(f / "beam" / "M.mtx")).toarray()
    A[0, 1] += 1.0
    np.save(f / "beam" / "M.npy", A)
    d["model"]["mass"]["path"] = "beam/M.npy"


def case_cset_not_in_table(d, f):
    d["erd"]["cset"] = [[1, 2], [99, 2]]


def case_cset_free_rotation(d, f):
    d["erd"]["cset"] = [[1, 2], [1, 2 + 0]][:1]


def case_component_without_mass(d, f):
    d["erd"]["components"] = [1, 2, 6]


def case_too_many_modes(d, f):
    d["eigen"]["n_modes"] = 40


def case_wrong_extension(d, f):
    (f / "beam" / "fake.npy").write_text("%%MatrixMarket matrix coordinate real general\n1 1 1\n1 1 1\n")
    d["model"]["mass"]["path"] = "beam/fake.npy"


def case_pickle(d, f):
    np.save(f / "beam" / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    d["model"]["mass"]["path"] = "beam/obj.npy"


def case_missing_file(d, f):
    d["model"]["mass"]["path"] = "beam/nothere.mtx"


def case_bad_spec(d, f):
    d["erd"]["components"] = [2, 2]


def case_unknown_prestress(d, f):
    d["cases"][1]["prestress"] = ["thermal"]


def case_huge_header(d, f):
    (f / "beam" / "huge.mtx").write_text("%%MatrixMarket matrix coordinate real general\n"
                                         "1000000 1000000 1000000000000\n1 1 1\n")
    d["model"]["mass"]["path"] = "beam/huge.mtx"


BAD = [
    (case_nonsquare, r"model.mass .*expected a square matrix, got shape 22 x 21"),
    (case_mismatch, r"model.stiffness \(beam/bad.mtx\): size 20 x 20 does not match the DOF table's 22 DOF"),
    (case_nan, r"model.stiffness \(beam/K.npy\): contains NaN at row 4, column 4"),
    (case_mass_not_psd, r"model.mass \(beam/bad.mtx\): negative diagonal -1 at row 1; expected a positive semi-definite"),
    (case_mass_asymmetric, r"model.mass \(beam/M.npy\): the mass matrix is not symmetric"),
    (case_cset_not_in_table, r"erd.cset: grid 99 is not in the DOF table"),
    (case_cset_free_rotation, r"does not restrain the rigid motion .*rotation about z"),
    (case_component_without_mass, r"ERD component 1 \(translation x\) has no mass"),
    (case_too_many_modes, r"n_modes = 40 is more than the 22 DOF"),
    (case_wrong_extension, r"fake.npy.*not a NumPy .npy file"),
    (case_pickle, r"holds Python objects"),
    (case_missing_file, r"nothere.mtx.*file not found"),
    (case_bad_spec, r"spec erd.components"),
    (case_unknown_prestress, r"prestress 'thermal': no such matrix"),
    (case_huge_header, r"declares 1000000000000 entries"),
]


@pytest.mark.parametrize("edit,message", BAD, ids=[b[0].__name__ for b in BAD])
def test_bad_input_is_one_line_with_exit_2(beam_dir, capsys, edit, message):
    import re
    folder, spec = beam_dir
    mutate(folder, spec, edit)
    code, _, err = run_cli(spec, capsys)
    assert code == 2
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err


@pytest.mark.parametrize("var, value, says", [("FREEFREE_WORKER_THREADS", "abc", "valid integer"),
                                              ("FREEFREE_MAX_ATTEMPTS", "0", "greater than or equal to 1")])
def test_a_bad_setting_is_named_with_exit_2_not_a_traceback(monkeypatch, capsys, tmp_path, var, value, says):
    monkeypatch.setenv(var, value)
    monkeypatch.setenv("FREEFREE_DATA_DIR", str(tmp_path))
    assert main(["worker"]) == 2
    err = capsys.readouterr().err
    assert f"{var}={value!r}" in err and says in err and "Traceback" not in err
