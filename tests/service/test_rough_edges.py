"""What a new user meets first, over HTTP: a nonsymmetric stiffness refused at submission naming it, a typo'd
field named with the closest valid one, a JSON body sent without its content type, the FRF CSV of a job with
several cases."""
import json

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from tests.service.conftest import wait_job
from tests.service.test_api import upload, upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]


def test_a_nonsymmetric_stiffness_is_refused_at_submission_naming_the_matrix(make_client, beam_spec):
    c = make_client(queue="idle")
    K = scipy.io.mmread(str(beam_spec.parent / "beam" / "K.mtx")).toarray()
    K[2, 3] += 0.01 * np.abs(K).max()
    scipy.io.mmwrite(str(beam_spec.parent / "beam" / "Kbad.mtx"), sp.coo_matrix(K))
    r = upload(c, beam_spec.parent / "beam" / "Kbad.mtx")
    (meta,) = r.json()["matrices"]
    assert meta["symmetric"] is False and meta["asymmetry"] == pytest.approx(0.01, rel=1e-6)
    spec = upload_spec(c, beam_spec)
    spec["model"]["stiffness"] = {"id": meta["id"]}
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 422 and r.json()["code"] == "not_symmetric", r.text
    assert r.json()["message"].startswith("model.stiffness: not symmetric (max |A - A'| / max |A| = 1.00e-02")
    spec["model"]["geometric_stiffness"] = {"follower": {"id": meta["id"]}}      # a follower K^g may be
    spec["model"]["stiffness"] = upload_spec(c, beam_spec)["model"]["stiffness"]
    assert c.post("/v1/jobs", json=spec).status_code == 202


def test_a_typo_names_the_unknown_field_first_with_the_closest_valid_name(make_client, beam_spec):
    c = make_client(queue="idle")
    spec = upload_spec(c, beam_spec)
    spec["model"]["stifness"] = spec["model"].pop("stiffness")
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 422
    assert r.json()["message"] == ("model.stifness: unknown field (did you mean 'stiffness'?); "
                                   "model.stiffness: Field required"), r.text
    assert [d["loc"] for d in r.json()["details"]] == [["body", "model", "stiffness"], ["body", "model", "stifness"]]


def test_a_json_body_without_its_content_type_is_told_the_header(make_client, beam_spec):
    c = make_client(queue="idle")
    body = json.dumps(upload_spec(c, beam_spec))
    for headers in ({}, {"Content-Type": "application/x-www-form-urlencoded"}, {"Content-Type": "text/plain"}):
        r = c.post("/v1/jobs", content=body, headers=headers)
        assert r.status_code == 422, (headers, r.text)
        assert "Content-Type: application/json" in r.json()["message"], (headers, r.text)


def test_the_frf_csv_asks_for_the_case_when_several_have_the_output(make_client, redis_worker, beam_spec):
    c = make_client()
    spec = upload_spec(c, beam_spec)
    spec["frf"] = {"frequencies": {"start": 5.0, "stop": 60.0, "count": 12}, "damping": {"modal": 0.02},
                   "excitation": [{"dof": [11, 2], "amplitude": 1.0}], "outputs": [{"name": "tip", "dof": [11, 2]}]}
    job = wait_job(c, c.post("/v1/jobs", json=spec).json()["id"])
    assert job["status"] == "succeeded", job
    r = c.get(f"/v1/jobs/{job['id']}/frf/tip.csv")
    assert r.status_code == 422 and r.json()["code"] == "case_required" and "dead-controlled" in r.text
    one = c.get(f"/v1/jobs/{job['id']}/frf/tip.csv", params={"case": "dead"})
    assert one.status_code == 200 and "dead" in one.headers["content-disposition"]
