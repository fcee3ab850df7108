"""The API against a real Redis and a real ``freefree worker`` process."""
from __future__ import annotations

import io
import time
import json
from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import wait_job

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]


def upload(client, path: Path, headers=None, **data):
    with open(path, "rb") as f:
        return client.post("/v1/matrices", files={"file": (path.name, f)}, data=data, headers=headers or {})


def upload_spec(client, spec_path: Path, headers=None) -> dict:
    """Upload the files a CLI spec references; return the spec with ids."""
    spec = json.loads(spec_path.read_text())
    model = spec["model"]

    def swap(ref):
        r = upload(client, spec_path.parent / ref["path"], headers)
        assert r.status_code == 201, r.text
        (m,) = r.json()["matrices"]
        return {"id": m["id"]}
    for key in ("dof_table", "mass", "stiffness"):
        model[key] = swap(model[key])
    model["geometric_stiffness"] = {k: swap(v) for k, v in model["geometric_stiffness"].items()}
    return spec


def local_result(spec_path: Path) -> dict:
    """The spec's one-task result in this process (``freefree run``'s code path), on the workers' BLAS threads
    (one: FREEFREE_WORKER_THREADS unset), so that a service run agrees with it bit for bit (on other threads
    the sums, PARDISO's among them, round otherwise)."""
    from threadpoolctl import threadpool_limits
    from schemas.spec import parse_spec_json
    from jobs.inputs import local_resolver
    from jobs.runners import run_job, to_json_ready
    spec = parse_spec_json(spec_path.read_text())
    with threadpool_limits(limits=1):
        return to_json_ready(run_job(spec, local_resolver(spec_path.parent)))


def freqs(result) -> dict:
    return {c["name"]: np.array([m["frequency_hz"] for m in c["modes"]]) for c in result["cases"]}


def test_benchmark_1_over_http_matches_freefree_run(make_client, redis_worker, beam_spec):
    c = make_client()
    assert c.get("/readyz").status_code == 200
    spec = upload_spec(c, beam_spec)
    r = c.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/v1/jobs/{r.json()['id']}"
    assert int(r.headers["retry-after"]) >= 1
    job = wait_job(c, r.json()["id"])
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 1 and job["started_at"] and job["finished_at"]
    assert job["progress"] == {"stage": "done", "fraction": 1.0}
    res = c.get(f"/v1/jobs/{job['id']}/result")
    assert res.status_code == 200
    remote, local = freqs(res.json()), freqs(local_result(beam_spec))
    assert remote.keys() == local.keys() == {"unloaded", "dead", "dead-controlled"}
    for name in local:
        np.testing.assert_allclose(remote[name], local[name], rtol=1e-9, atol=1e-9)
    # the paper's controlled FE frequencies (docs/method.md section 8)
    np.testing.assert_allclose(remote["dead-controlled"][2:4], [31.88, 95.74], atol=0.01)
    listed = c.get("/v1/jobs").json()
    assert listed["jobs"][0]["id"] == job["id"] and listed["total"] >= 1


def test_upload_metadata_and_delete(make_client, beam_spec):
    c = make_client()
    r = upload(c, beam_spec.parent / "beam" / "K.mtx")
    assert r.status_code == 201, r.text
    (m,) = r.json()["matrices"]
    assert m["format"] == "mtx" and m["shape"] == [22, 22] and m["symmetric"] is True and len(m["sha256"]) == 64
    import hashlib
    assert m["sha256"] == hashlib.sha256((beam_spec.parent / "beam" / "K.mtx").read_bytes()).hexdigest()
    assert c.get(f"/v1/matrices/{m['id']}").json()["id"] == m["id"]
    buf = io.BytesIO()
    np.save(buf, np.arange(6.0).reshape(2, 3))
    r = c.post("/v1/matrices", files={"file": ("A.bin", buf.getvalue())}, data={"format": "npy"})
    assert r.status_code == 201, r.text
    assert r.json()["matrices"][0]["shape"] == [2, 3] and r.json()["matrices"][0]["symmetric"] is False
    assert c.delete(f"/v1/matrices/{m['id']}").status_code == 204
    assert c.get(f"/v1/matrices/{m['id']}").status_code == 404


def test_auth_isolation(make_client, redis_worker, beam_spec):
    c = make_client(api_keys="alice:key-a,bob:key-b")
    alice, bob = {"Authorization": "Bearer key-a"}, {"Authorization": "Bearer key-b"}
    assert c.get("/v1/jobs").status_code == 401
    assert c.get("/v1/jobs", headers={"Authorization": "Bearer nope"}).status_code == 401
    spec = upload_spec(c, beam_spec, alice)
    mid = spec["model"]["mass"]["id"]
    assert c.get(f"/v1/matrices/{mid}", headers=alice).status_code == 200
    assert c.get(f"/v1/matrices/{mid}", headers=bob).status_code == 404
    assert c.delete(f"/v1/matrices/{mid}", headers=bob).status_code == 404
    r = c.post("/v1/jobs", json=spec, headers=bob)          # bob cannot use alice's matrices
    assert r.status_code == 422 and r.json()["code"] == "unknown_matrix"
    r = c.post("/v1/jobs", json=spec, headers=alice)
    assert r.status_code == 202, r.text
    jid = r.json()["id"]
    for path in (f"/v1/jobs/{jid}", f"/v1/jobs/{jid}/result"):
        assert c.get(path, headers=bob).status_code == 404
    assert c.post(f"/v1/jobs/{jid}/cancel", headers=bob).status_code == 404
    assert all(j["id"] != jid for j in c.get("/v1/jobs", headers=bob).json()["jobs"])
    assert wait_job(c, jid, headers=alice)["status"] == "succeeded"


def test_idempotency_key_returns_same_job(make_client, beam_spec):
    c = make_client(queue="idle")
    spec = upload_spec(c, beam_spec)
    a = c.post("/v1/jobs", json=spec, headers={"Idempotency-Key": "k1"})
    b = c.post("/v1/jobs", json=spec, headers={"Idempotency-Key": "k1"})
    assert a.status_code == b.status_code == 202 and a.json()["id"] == b.json()["id"]
    other = dict(spec, name="another")
    assert c.post("/v1/jobs", json=other, headers={"Idempotency-Key": "k1"}).status_code == 409
    assert c.post("/v1/jobs", json=spec).json()["id"] != a.json()["id"]


def test_an_idempotency_key_bound_before_a_new_spec_default_still_returns_its_job(make_client, beam_spec):
    """A job recorded before a field with a default joined the schema (its spec and hash without the field):
    the same spec sent again with that key is the same job; a different one is still a conflict."""
    import hashlib
    from sqlalchemy import update
    from jobs import tables as t
    c = make_client(queue="idle")
    spec = upload_spec(c, beam_spec)
    jid = c.post("/v1/jobs", json=spec, headers={"Idempotency-Key": "k-old"}).json()["id"]
    st = c.app.state.store
    old = json.loads(json.dumps(st.get_job(jid)["spec"]))
    old["eigen"].pop("refine")                                  # as recorded before eigen.refine existed
    old_hash = hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
    with st.db.writing() as conn:
        conn.execute(update(t.jobs).where(t.jobs.c.id == jid).values(spec=json.dumps(old)))
        conn.execute(update(t.idempotency).where(t.idempotency.c.job_id == jid).values(spec_sha256=old_hash))
    again = c.post("/v1/jobs", json=spec, headers={"Idempotency-Key": "k-old"})
    assert again.status_code == 202 and again.json()["id"] == jid
    other = c.post("/v1/jobs", json=dict(spec, name="another"), headers={"Idempotency-Key": "k-old"})
    assert other.status_code == 409 and other.json()["code"] == "idempotency_conflict"


def test_result_409_while_queued_then_cancel(make_client, beam_spec):
    c = make_client(queue="idle")
    r = c.post("/v1/jobs", json=upload_spec(c, beam_spec))
    jid = r.json()["id"]
    res = c.get(f"/v1/jobs/{jid}/result")
    assert res.status_code == 409 and res.json()["code"] == "not_finished"
    assert c.get(f"/v1/jobs/{jid}").json()["status"] == "queued"
    r = c.post(f"/v1/jobs/{jid}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert c.get(f"/v1/jobs/{jid}/result").status_code == 409


def test_unknown_ids_are_404(make_client):
    c = make_client()
    for path in ("/v1/jobs/job_" + "0" * 32, "/v1/jobs/nonsense", "/v1/jobs/../../etc/passwd",
                 "/v1/jobs/job_" + "0" * 32 + "/result", "/v1/matrices/mat_" + "1" * 32, "/v1/matrices/x"):
        r = c.get(path)
        assert r.status_code == 404, path
        assert set(r.json()) >= {"code", "message"}
    assert c.post("/v1/jobs/job_" + "0" * 32 + "/cancel").status_code == 404


def test_path_reference_and_bad_specs_are_422(make_client, beam_spec):
    c = make_client()
    r = c.post("/v1/jobs", json=json.loads(beam_spec.read_text()))
    assert r.status_code == 422 and r.json()["code"] == "path_reference"
    assert "upload" in r.json()["message"]
    spec = upload_spec(c, beam_spec)
    bad = json.loads(json.dumps(spec))
    bad["eigen"]["n_modes"] = 0
    r = c.post("/v1/jobs", json=bad)
    assert r.status_code == 422 and r.json()["code"] == "invalid_request" and "n_modes" in r.json()["message"]
    swapped = json.loads(json.dumps(spec))
    swapped["model"]["mass"] = spec["model"]["dof_table"]
    r = c.post("/v1/jobs", json=swapped)
    assert r.status_code == 422 and "DOF table" in r.json()["message"]
    assert c.post("/v1/jobs", content=b"{not json", headers={"content-type": "application/json"}).status_code == 422


def _npy_bytes(a, **kw) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, **kw)
    return buf.getvalue()


@pytest.mark.parametrize("name,content,needle", [
    ("trunc.npy", _npy_bytes(np.eye(50))[:3000], "truncated"),
    ("magic.npy", b"this is not numpy at all", "magic"),
    ("pickle.npy", _npy_bytes(np.array([{"a": 1}, None], dtype=object), allow_pickle=True), "pickle"),
    ("magic.npz", b"not a zip file", "magic"),
    ("huge.mtx", b"%%MatrixMarket matrix coordinate real general\n1000000 1000000 1000000000000\n", "limit"),
    ("trunc.mtx", b"%%MatrixMarket matrix coordinate real general\n3 3 5\n1 1 1.0\n", "truncated"),
    ("bad.csv", b"\x00\x01\x02garbage", ""),
    ("empty.mtx", b"", "empty"),
    ("noext.bin", b"abc", "format"),
])
def test_bad_uploads_are_4xx_with_message(make_client, name, content, needle):
    c = make_client()
    r = c.post("/v1/matrices", files={"file": (name, content)})
    assert 400 <= r.status_code < 500, (r.status_code, r.text)
    body = r.json()
    assert body["code"] and body["message"]
    assert needle.lower() in body["message"].lower(), body


def test_oversize_upload_is_413(make_client):
    c = make_client(max_upload_bytes=10_000)
    big = _npy_bytes(np.zeros((60, 60)))
    r = c.post("/v1/matrices", files={"file": ("big.npy", big)})
    assert r.status_code == 413 and "limit" in r.json()["message"]

    def chunked():          # no Content-Length: the limit is enforced while streaming
        boundary = b"XyZ"
        yield b"--" + boundary + b'\r\nContent-Disposition: form-data; name="file"; filename="big.npy"\r\n\r\n'
        for i in range(0, len(big), 4096):
            yield big[i:i + 4096]
        yield b"\r\n--" + boundary + b"--\r\n"
    r = c.post("/v1/matrices", content=chunked(), headers={"content-type": "multipart/form-data; boundary=XyZ"})
    assert r.status_code == 413, r.text
    assert not list((c.app.state.store.uploads).iterdir())      # partial upload removed
    small = _npy_bytes(np.eye(3))
    assert c.post("/v1/matrices", files={"file": ("s.npy", small)}).status_code == 201


def test_not_multipart_is_415(make_client):
    c = make_client()
    r = c.post("/v1/matrices", content=b"raw", headers={"content-type": "application/octet-stream"})
    assert r.status_code == 415 and r.json()["message"]
    r = c.post("/v1/matrices", data={"format": "npy"}, files={"other": ("x", b"1")})
    assert r.status_code == 422 and "'file'" in r.json()["message"]


def test_npz_with_a_non_array_member_is_422(make_client):
    import zipfile
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("notes.txt", b"hello")
    r = make_client().post("/v1/matrices", files={"file": ("odd.npz", buf.getvalue())})
    assert r.status_code == 422 and r.json()["message"], r.text


def test_per_principal_limits_on_active_jobs_and_stored_bytes(make_client, beam_spec, tmp_path):
    c = make_client(queue="idle", max_concurrent_jobs=1, api_keys="alice:ka,bob:kb")
    alice, bob = {"Authorization": "Bearer ka"}, {"Authorization": "Bearer kb"}
    spec_a = upload_spec(c, beam_spec, alice)
    assert c.post("/v1/jobs", json=spec_a, headers=alice).status_code == 202     # stays queued (idle queue)
    r = c.post("/v1/jobs", json=spec_a, headers=alice)
    assert r.status_code == 429 and r.json()["code"] == "too_many_jobs", r.text
    spec_b = upload_spec(c, beam_spec, bob)                                        # bob is not limited by alice
    assert c.post("/v1/jobs", json=spec_b, headers=bob).status_code == 202
    small = make_client(max_stored_bytes=3000, api_keys="carol:kc")
    carol = {"Authorization": "Bearer kc"}
    assert upload(small, beam_spec.parent / "beam" / "K.mtx", carol).status_code == 201   # 2138 bytes
    r = upload(small, beam_spec.parent / "beam" / "M.mtx", carol)
    assert r.status_code == 403 and r.json()["code"] == "quota_exceeded", r.text
    assert "past the stored-bytes limit of 3000" in r.json()["message"]


def test_cancelling_a_running_job_frees_its_worker_at_once(make_client, redis_worker, beam_spec):
    """A liquid whose condensation runs for about 30 s with no progress report in between is cancelled once
    it runs: the pool process computing it is terminated and the worker (one process) runs the next job at
    once, not after the condensation; the cancelled job stays cancelled."""
    c = make_client()
    slow = {"type": "liquid", "name": "slow", "liquid": {
        "shape": "cylinder", "dims": [1.0, 3.0], "fill_height": 2.0, "density": 1000, "gravity": 9.81,
        "mesh": 24, "on_grid": {"grid": 1, "position": [0, 0, 0]}}}
    jid = c.post("/v1/jobs", json=slow).json()["id"]
    t0 = time.monotonic()
    while c.get(f"/v1/jobs/{jid}").json()["status"] != "running":
        assert time.monotonic() - t0 < 60, "the slow job never started"
        time.sleep(0.1)
    time.sleep(1.0)                                       # inside its condensation
    t0 = time.monotonic()
    assert c.post(f"/v1/jobs/{jid}/cancel").json()["status"] == "cancelled"
    quick = c.post("/v1/jobs", json=upload_spec(c, beam_spec)).json()["id"]
    assert wait_job(c, quick, timeout=90)["status"] == "succeeded"
    assert time.monotonic() - t0 < 15, time.monotonic() - t0
    assert c.get(f"/v1/jobs/{jid}").json()["status"] == "cancelled"


def test_a_job_is_stopped_once_however_often_it_is_cancelled(make_client, beam_spec):
    c = make_client(queue="idle")
    stopped = []
    c.app.state.stop_job = lambda st, rec: stopped.append(rec["id"])
    jid = c.post("/v1/jobs", json=upload_spec(c, beam_spec)).json()["id"]
    for _ in range(3):
        assert c.post(f"/v1/jobs/{jid}/cancel").json()["status"] == "cancelled"
    assert stopped == [jid]
