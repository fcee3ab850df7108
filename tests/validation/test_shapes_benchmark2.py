"""Benchmark 2's picture as numbers: with local sensing (the c-set clamps the beam's end s = 0 to the RRF)
the controlled rotational rigid-body mode is not a rigid rotation of the beam. The beam bends so that the
dead compression N does no work on it; its deformation relative to the chord, u(s) / theta, is compared with
the semi-analytical sine series' null mode (the controlled spring C from root finding, docs/method.md section 8),
read from the mode-shape download ``freefree run`` writes."""
import json
import subprocess
import sys

import numpy as np
from scipy.linalg import null_space

from cli.validate import EI, LENGTH, MU, N_COMPRESSION, write_beam_example
from freefree.shapes import decode
from freefree.validation.semianalytic import _solve_matrices, control_stiffness_series

TERMS = 60


def _series_deformation(s: np.ndarray) -> np.ndarray:
    """u(s) / theta of the controlled rotational null mode of the series model (Y dropped: K has no Y)."""
    N = -N_COMPRESSION
    C = control_stiffness_series(length=LENGTH, mu=MU, EI=EI, axial_force=N, cset="clamped", n_terms=TERMS)
    _, K = _solve_matrices(LENGTH, MU, EI, N, "clamped", C, TERMS)
    x = null_space(K[1:, 1:], rcond=1e-9)[:, 0]           # (theta, A_1..A_K)
    n = np.arange(1, TERMS + 1)
    u = np.sin(np.outer(s, n) * np.pi / LENGTH) @ x[1:]
    return u / x[0]


def test_the_controlled_rotation_of_benchmark_2_bends_the_beam_as_the_series_says(tmp_path):
    spec_path = write_beam_example(tmp_path, cset="clamped")
    spec = json.loads(spec_path.read_text())
    spec["cases"] = [{"name": "dead-controlled", "prestress": ["dead"], "control": True}]
    spec["eigen"]["shapes"] = {"modes": 4}
    spec["model"]["drawing"] = {"path": "beam/drawing.csv"}          # the beam's 10 elements, for viewers
    spec_path.write_text(json.dumps(spec))
    out = subprocess.run([sys.executable, "-m", "cli.main", "run", str(spec_path), "-o", str(tmp_path / "r.json")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "r.json").read_text())
    ref = result["cases"][0]["shapes"]
    header, values = decode(open(ref["file"], "rb").read())
    assert ref["bytes"] == len(open(ref["file"], "rb").read()) and header["case"] == "dead-controlled"
    assert header["components"] == [2, 6] and values.shape == (4, 11, 2)
    assert header["edges"] == [[i, i + 1] for i in range(10)] and ref["edges"] == 10
    x = np.array(header["xyz"])[:, 0]
    rigid = [k for k, m in enumerate(header["modes"]) if m["type"] == "rigid"]
    assert len(rigid) == 2
    # the two zero modes span {translation, controlled rotation}: take the one that rotates the chord most
    y = values[rigid, :, 0].astype(float)
    chord = (y[:, -1] - y[:, 0]) / LENGTH
    k = int(np.argmax(np.abs(chord)))
    u = (y[k] - y[k, 0] - chord[k] * x) / chord[k]            # bending relative to the chord, per radian
    ref_u = _series_deformation(x)
    assert np.abs(ref_u).max() > 1e-3 * LENGTH                # the beam does bend: not a rigid rotation
    np.testing.assert_allclose(u, ref_u, atol=2e-3 * np.abs(ref_u).max())
