"""A busy worker is not a lost worker: a job inside one long GIL-holding LAPACK call (a dense nonsymmetric
eigen solve) keeps its heartbeat, and a job whose frequency-response chunks wait in the queue behind it is not
requeued; both finish on their first attempt. Real Redis, a real worker process, a stale limit of 1.5 s."""
from __future__ import annotations

import copy
import sys
import time
import uuid

import pytest
import scipy.io
import scipy.sparse as sp

from tests.service.conftest import base_env, start, stop, wait_job
from tests.service.test_api import upload, upload_spec

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]
STALE = 1.5


@pytest.fixture
def follower_files(tmp_path):
    """A 1,600-DOF beam with follower prestress (nonsymmetric K^cor): one dense scipy.linalg.eig of several
    seconds, during which the worker's interpreter does not run."""
    from freefree.builders.beam2d import planar_beam
    from freefree.formats.matrices import write_dof_table
    n = 800          # about 8 s of ggev on a quiet 2-core machine (at 1,000 DOF it took 2 s, too short)
    b = planar_beam(n_elements=n, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    write_dof_table(tmp_path / "dofs.csv", b.dofs)
    for name, A in (("M", b.mass), ("K", b.stiffness), ("KG", b.geometric_stiffness["follower"]),
                    ("KC", b.follower_correction)):
        scipy.io.mmwrite(tmp_path / f"{name}.mtx", sp.csr_matrix(A))
    return tmp_path, n


def _ids(c, folder):
    out = {}
    for key, fname in (("dof_table", "dofs.csv"), ("mass", "M.mtx"), ("stiffness", "K.mtx"), ("KG", "KG.mtx"),
                       ("KC", "KC.mtx")):
        r = upload(c, folder / fname)
        assert r.status_code == 201, r.text
        out[key] = {"id": r.json()["matrices"][0]["id"]}
    return out


def test_long_lapack_call_and_queued_chunks_are_not_taken_for_lost_workers(redis_env, tmp_path_factory,
                                                                           follower_files, beam_spec):
    from fastapi.testclient import TestClient

    from service.main import create_app
    from jobs.settings import Settings
    folder, n = follower_files
    data, logs = tmp_path_factory.mktemp("busydata"), tmp_path_factory.mktemp("busylogs")
    queue = f"freefree-busy-{uuid.uuid4().hex[:8]}"
    settings = Settings(_env_file=None, broker_url=redis_env["broker_url"], queue=queue, data_dir=data,
                        heartbeat_seconds=0.2, stale_after_seconds=STALE)
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=queue,
                   FREEFREE_HEARTBEAT_SECONDS=0.2)
    worker = None
    with TestClient(create_app(settings)) as c:
        chunked = upload_spec(c, beam_spec)
        chunked["frf"] = {"frequencies": {"start": 5.0, "stop": 250.0, "count": 60}, "method": "direct",
                          "chunks": 3, "damping": {"structural": 0.02}, "excitation": [{"dof": [11, 2]}],
                          "outputs": [{"name": "tip", "dof": [11, 2]}]}
        ids = _ids(c, folder)
        long_job = {"model": {"dof_table": ids["dof_table"], "mass": ids["mass"], "stiffness": ids["stiffness"],
                              "geometric_stiffness": {"follower": ids["KG"]}, "follower_correction": ids["KC"]},
                    "erd": {"components": [2, 6], "cset": [[1, 2], [n + 1, 2]]},
                    # a third of the modes or more: every pair by LAPACK ggev, one long GIL-holding call
                    "eigen": {"n_modes": 540, "method": "dense"},
                    "cases": [{"name": "follower", "prestress": ["follower", "follower_correction"]}]}
        # both queued before the worker starts: it runs the chunked job's dispatch first, then the long
        # job, while the three chunks wait behind it
        a = c.post("/v1/jobs", json=copy.deepcopy(chunked)).json()["id"]
        b = c.post("/v1/jobs", json=long_job).json()["id"]
        worker = start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(data), "--concurrency", "1"],
                       env, logs / "worker.log")
        try:
            st, seen = c.app.state.store, set()
            t0 = time.monotonic()
            while any(st.get_job(j)["status"] not in ("succeeded", "failed", "cancelled") for j in (a, b)):
                for j in (a, b):
                    seen.add((j, st.get_job(j)["progress"]["stage"]))
                assert time.monotonic() - t0 < 150, [st.get_job(j) for j in (a, b)]
                time.sleep(0.05)
            ja, jb = wait_job(c, a, timeout=5), wait_job(c, b, timeout=5)
        finally:
            stop(worker)
    assert jb["status"] == "succeeded" and ja["status"] == "succeeded", (ja, jb, (logs / "worker.log").read_text()[-3000:])
    assert not [s for s in seen if s[1].startswith("requeued")], sorted(seen)
    assert ja["attempts"] == 1 and jb["attempts"] == 1, (ja["attempts"], jb["attempts"])
    took = lambda j: (_t(j["finished_at"]) - _t(j["started_at"]))    # noqa: E731
    assert took(jb) > 2 * STALE, "the long job was too short to test anything"
    assert _t(ja["finished_at"]) > _t(jb["finished_at"]), "the chunks did not wait behind the long job"


def _t(s: str) -> float:
    import datetime as dt
    return dt.datetime.fromisoformat(s).timestamp()
