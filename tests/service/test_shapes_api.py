"""The mode-shape download over HTTP (real Redis and worker): its size, and its values against the shapes the
same job reports at named DOF (eigen.shape_dofs)."""
import json
import struct

import numpy as np
import pytest

from freefree.shapes import decode
from tests.service.conftest import wait_job
from tests.service.test_api import upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]


def test_shapes_download_size_values_and_errors(make_client, redis_worker, beam_spec):
    c = make_client()
    spec = upload_spec(c, beam_spec)
    named = [[g, comp] for g in (1, 4, 11) for comp in (2, 6)]
    spec["eigen"].update(shapes={"modes": 5}, shape_dofs=named)
    with open(beam_spec.parent / "beam" / "drawing.csv", "rb") as f:
        up = c.post("/v1/matrices", files={"file": ("drawing.csv", f)})
    assert up.status_code == 201 and up.json()["matrices"][0]["kind"] == "drawing", up.text
    assert up.json()["matrices"][0]["n_elements"] == 10
    spec["model"]["drawing"] = {"id": up.json()["matrices"][0]["id"]}
    wrong = c.post("/v1/jobs", json={**spec, "model": {**spec["model"], "drawing": spec["model"]["mass"]}})
    assert wrong.status_code == 422 and "model.drawing: " in wrong.json()["message"] \
        and "is a matrix, not a CSV drawing" in wrong.json()["message"], wrong.text
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"])
    assert job["status"] == "succeeded", job
    result = c.get(f"/v1/jobs/{job['id']}/result").json()
    for case in result["cases"]:
        ref = case["shapes"]
        got = c.get(ref["download"])
        assert got.status_code == 200 and got.headers["content-type"] == "application/octet-stream"
        blob = got.content
        (hlen,) = struct.unpack("<I", blob[8:12])
        header, values = decode(blob)
        assert len(blob) == ref["bytes"] == 12 + hlen + 4 * 5 * 11 * 2
        assert header["case"] == case["name"] and values.shape == (5, 11, 2) and header["grids"] == list(range(1, 12))
        assert header["edges"] == [[i, i + 1] for i in range(10)]
        assert [m["frequency_hz"] for m in header["modes"]] == [m["frequency_hz"] for m in case["modes"][:5]]
        at = np.array(case["mode_shapes"]["values"])[:5]          # modes x named DOF
        for j, (g, comp) in enumerate(named):
            np.testing.assert_allclose(values[:, header["grids"].index(g), header["components"].index(comp)],
                                       at[:, j], rtol=1e-5, atol=1e-6 * np.abs(at).max())
    many = c.get(f"/v1/jobs/{job['id']}/shapes")
    assert many.status_code == 422 and many.json()["code"] == "case_required" and "dead-controlled" in many.text
    assert c.get(f"/v1/jobs/{job['id']}/shapes", params={"case": "nope"}).status_code == 404
    plain = json.loads(beam_spec.read_text())
    spec.pop("eigen")
    r = c.post("/v1/jobs", json={**spec, "eigen": {"n_modes": plain["eigen"]["n_modes"]}})
    job2 = wait_job(c, r.json()["id"])
    none = c.get(f"/v1/jobs/{job2['id']}/shapes", params={"case": "dead"})
    assert none.status_code == 404 and "eigen.shapes" in none.json()["message"]
