"""Frequency response over HTTP: result curves, CSV and SVG downloads, and 422 for bad FRF spec parts."""
from __future__ import annotations

import copy
import csv
import io
import json

import numpy as np
import pytest

from tests.service.conftest import wait_job
from tests.service.test_api import upload, upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]

FRF = {"frequencies": {"start": 5.0, "stop": 250.0, "count": 200, "clustered": True},
       "damping": {"modal": 0.01}, "excitation": [{"dof": [11, 2]}],
       "outputs": [{"name": "tip_acc", "dof": [11, 2], "unit": "m/s^2"}]}


@pytest.fixture
def frf_spec(make_client, beam_spec):
    c = make_client()
    spec = upload_spec(c, beam_spec)
    spec["frf"] = copy.deepcopy(FRF)
    return c, spec


def test_frf_job_gives_curves_csv_and_svg(frf_spec, redis_worker):
    c, spec = frf_spec
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"])
    assert job["status"] == "succeeded", job
    result = c.get(f"/v1/jobs/{job['id']}/result").json()
    assert result["comparison"]["outputs"][0]["name"] == "tip_acc"
    curve = result["cases"][2]["frf"]["outputs"][0]
    r = c.get(f"/v1/jobs/{job['id']}/frf/tip_acc.csv", params={"case": "dead-controlled"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert len(rows) == len(result["cases"][2]["frf"]["frequency_hz"]) + 1
    mag_col = [i for i, h in enumerate(rows[0]) if "magnitude" in h][0]
    np.testing.assert_allclose([float(x[mag_col]) for x in rows[1:]], curve["magnitude"], rtol=1e-9)
    svg = c.get(f"/v1/jobs/{job['id']}/frf/tip_acc.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    assert "dead-controlled" in svg.text and "unloaded" in svg.text
    assert c.get(f"/v1/jobs/{job['id']}/frf/nothing.svg").status_code == 404
    assert c.get(f"/v1/jobs/{job['id']}/frf/tip_acc.csv", params={"case": "nope"}).status_code == 404


@pytest.mark.parametrize("edit,message", [
    (lambda f: f["outputs"].append({"name": "x", "dof": [99, 2]}), "frf.outputs[x].dof: grid 99 is not in the DOF table"),
    (lambda f: f.update(damping={"modal": -0.1}), "greater than or equal to 0"),
    (lambda f: f.update(frequencies={"values": []}), "values is empty"),
    (lambda f: f.update(frequencies={"start": 1, "stop": 2, "count": 50000}), "more than the configured limit"),
], ids=["output-dof", "negative-damping", "empty-grid", "too-many-points"])
def test_bad_frf_parts_are_422(frf_spec, edit, message):
    c, spec = frf_spec
    edit(spec["frf"])
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 422, r.text
    assert message in r.text


def test_otm_with_wrong_columns_is_422(frf_spec, tmp_path):
    c, spec = frf_spec
    np.save(tmp_path / "otm.npy", np.ones((2, 21)))
    r = upload(c, tmp_path / "otm.npy")
    assert r.status_code == 201, r.text
    spec["frf"]["outputs"].append({"name": "iface", "otm": {"id": r.json()["matrices"][0]["id"]}})
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 422 and "frf.outputs[iface].otm" in r.text and "21 columns" in r.text, r.text


def test_cset_dof_not_in_the_table_is_422_at_submission(frf_spec):
    c, spec = frf_spec
    spec["erd"]["cset"] = [[1, 2], [77, 2]]
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 422 and "erd.cset: grid 77 is not in the DOF table" in r.text, r.text


@pytest.fixture(scope="module")
def second_worker(redis_env, data_dir, tmp_path_factory):
    """A second real worker on the same queue and data directory."""
    import sys

    from tests.service.conftest import base_env, start, stop
    log = tmp_path_factory.mktemp("logs2") / "worker2.log"
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=redis_env["queue"])
    proc = start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(data_dir), "--concurrency", "1"],
                 env, log)
    yield proc
    stop(proc)


def test_direct_frf_in_chunks_on_two_workers_equals_one_run(frf_spec, redis_worker, second_worker, beam_spec):
    """frf.chunks splits the direct solve into worker tasks; the joined result is the single-run result."""
    from tests.service.test_api import local_result
    c, spec = frf_spec
    spec["frf"].update(method="direct", chunks=4, frequencies={"start": 5.0, "stop": 250.0, "count": 120})
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    job = wait_job(c, r.json()["id"], timeout=90)
    assert job["status"] == "succeeded", job
    joined = c.get(f"/v1/jobs/{job['id']}/result").json()
    local_spec = json.loads(beam_spec.read_text())
    local_spec["frf"] = spec["frf"]
    beam_spec.write_text(json.dumps(local_spec))
    single = local_result(beam_spec)            # one process, all chunks at once (round-off near resonance
                                                # differs with the BLAS blocking of the chunk: 5e-12 seen)
    for cj, cs in zip(joined["cases"], single["cases"]):
        assert cj["frf"]["frequency_hz"] == cs["frf"]["frequency_hz"]
        np.testing.assert_allclose(cj["frf"]["outputs"][0]["real"], cs["frf"]["outputs"][0]["real"], rtol=1e-10)
        np.testing.assert_allclose(cj["frf"]["outputs"][0]["imag"], cs["frf"]["outputs"][0]["imag"], rtol=1e-10)
        assert cj["frf"]["solver"]["chunks"] == 4
    assert joined["provenance"]["chunks"] == 4
