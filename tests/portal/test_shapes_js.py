"""The viewer's reading of the mode-shape download (js/shapes.js) and its deformed positions
(js/viewer/deform.js), no DOM, run in Node where it is installed, on files written by freefree.shapes.encode."""
from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from freefree.shapes import encode
from service.portal import STATIC

NODE = shutil.which("node")

SCRIPT = r"""
import { readFileSync } from 'node:fs';
import { ModeShapes } from '%s';
import { bounds, deform, largest, lift, magnitudes } from '%s';
const [file, k, factor] = process.argv.slice(-3);
const bytes = readFileSync(file);
let out;
try {
  const s = new ModeShapes(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
  const mode = s.mode(Number(k));
  const mags = magnitudes(new Float32Array(s.nGrids), mode, s.nComponents, s.translation);
  out = {
    case: s.caseName, n: [s.nModes, s.nGrids, s.nComponents], translation: s.translation,
    view: mode.buffer === s.values.buffer, mode: Array.from(mode, (v) => (Number.isNaN(v) ? null : v)),
    edges: Array.from(s.edges), heights: Array.from(s.heights(Number(k))),
    magnitudes: Array.from(mags), largest: largest(mags, s.heights(Number(k))),
    moved: Array.from(deform(new Float32Array(3 * s.nGrids), s.xyz, mode, s.nComponents, s.translation, Number(factor))),
    lifted: Array.from(lift(new Float32Array(3 * s.surface.n), s.surface.xyz, s.heights(Number(k)), Number(factor))),
    bounds: bounds(s.xyz, s.surface.xyz),
  };
} catch (e) {
  out = { error: e.message };
}
console.log(JSON.stringify(out));
"""


def run(blob: bytes, tmp_path, k=0, factor=1.0) -> dict:
    if NODE is None:
        pytest.skip("node is not installed")
    path = tmp_path / "case.shapes.bin"
    path.write_bytes(blob)
    code = SCRIPT % ((STATIC / "js" / "shapes.js").as_uri(), (STATIC / "js" / "viewer" / "deform.js").as_uri())
    out = subprocess.run([NODE, "--input-type=module", "-e", code, str(path), str(k), str(factor)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def header(grids=3, surface=2, components=(2, 3, 6)):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-1, 1, (grids, 3)).round(3)
    sxyz = rng.uniform(-1, 1, (surface, 3)).round(3)
    return {"case": "free", "modes": [{"mode": 1}, {"mode": 2}], "grids": list(range(1, grids + 1)),
            "xyz": xyz.tolist(), "components": list(components), "n_grids_model": grids, "decimated": False,
            "free_surface": {"grids": list(range(100, 100 + surface)), "xyz": sxyz.tolist(),
                             "heights": rng.uniform(-1, 1, (2, surface)).round(3).tolist()},
            "edges": [[0, 1], [1, 2]]}


def test_the_download_is_read_as_one_float32_array_and_a_mode_is_a_view_into_it(tmp_path):
    head = header()
    values = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3) / 7
    values[1, 2, 0] = np.nan                                      # grid 3 lacks component 2 in this file
    out = run(encode(head, values), tmp_path, k=1, factor=0.5)
    assert out["case"] == "free" and out["n"] == [2, 3, 3] and out["view"]
    assert out["translation"] == [-1, 0, 1]                       # no component 1; 2 and 3 at columns 0, 1
    expected = values[1].ravel().tolist()
    assert [None if np.isnan(v) else pytest.approx(v) for v in expected] == out["mode"]
    assert out["edges"] == [0, 1, 1, 2]
    assert out["heights"] == pytest.approx(head["free_surface"]["heights"][1])
    # translations move the grids (rotations, component 6, do not); a missing component moves nothing
    t = np.nan_to_num(values[1][:, :2])
    moved = np.array(head["xyz"], np.float32)
    moved[:, 1:] += 0.5 * t
    assert np.array(out["moved"]).reshape(-1, 3) == pytest.approx(moved, abs=1e-6)
    assert out["magnitudes"] == pytest.approx(np.hypot(t[:, 0], t[:, 1]).tolist(), rel=1e-6)
    surface = np.array(head["free_surface"]["xyz"])
    surface[:, 2] += 0.5 * np.array(head["free_surface"]["heights"][1])
    assert np.array(out["lifted"]).reshape(-1, 3) == pytest.approx(surface, abs=1e-6)
    assert out["largest"] == pytest.approx(max(np.hypot(t[:, 0], t[:, 1]).max(),
                                               np.abs(head["free_surface"]["heights"][1]).max()), rel=1e-6)
    everything = np.vstack([head["xyz"], head["free_surface"]["xyz"]])
    assert out["bounds"]["extent"] == pytest.approx(np.ptp(everything, axis=0).tolist(), abs=1e-6)


@pytest.mark.parametrize("damage,message", [
    (lambda b: b"XXXXXXXX" + b[8:], "FFSHAPE1 magic bytes are missing"),
    (lambda b: b[:-4], "does not match"),
    (lambda b: b[:8] + (10 ** 6).to_bytes(4, "little") + b[12:], "does not fit the file"),
])
def test_a_damaged_download_is_refused_with_a_reason(tmp_path, damage, message):
    blob = encode(header(), np.zeros((2, 3, 3), np.float32))
    assert message in run(damage(blob), tmp_path)["error"]
