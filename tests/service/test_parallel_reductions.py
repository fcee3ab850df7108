"""Parts reduced side by side by real workers (a real Redis, ``freefree serve`` and ``freefree worker``
processes): the launcher with both parts reduced in the job equals the one-task run, a second job reuses
both reductions, and a worker process SIGKILLed inside each crash window (a part's reduction kept but its
chunk not marked done; every chunk done but the assembled result not written) still ends the job with the
same result, each part reduced once."""
from __future__ import annotations

import json
import os
import re
import signal
import time
import uuid
from pathlib import Path

import httpx
import pytest

from cli.examples import write_launcher_job
from jobs.reductions import Reductions
from jobs.store import Store
from tests.jobs.test_reductions import same
from tests.service.conftest import base_env, free_port, stop
from tests.service.test_api import local_result
from tests.service.test_crashes import _db_env, _serve, _wait_all, _worker
from tests.service.test_substructure_api import upload_refs

pytestmark = [pytest.mark.service, pytest.mark.slow, pytest.mark.timeout(300)]
PARTS = ("vehicle", "payload")


def coarse_launcher(folder: Path, **settings) -> tuple[Path, dict]:
    """launcher_reduced.json with a coarse FRF (and the spec's top-level ``settings``), and its one-task
    result (``freefree run``'s code path)."""
    path = write_launcher_job(folder)["reduced"]
    spec = json.loads(path.read_text())
    spec["frf"]["frequencies"]["count"] = 40
    path.write_text(json.dumps({**spec, **settings}))
    return path, local_result(path)


@pytest.fixture(scope="module")
def launcher(tmp_path_factory) -> tuple[Path, dict]:
    return coarse_launcher(tmp_path_factory.mktemp("launcher"))


def _start(tmp_path: Path, database_url, concurrency: int = 2, **env):
    queue = f"freefree-parts-{uuid.uuid4().hex[:8]}"
    from tests.service.conftest import redis_url
    e = base_env(FREEFREE_BROKER_URL=redis_url(), FREEFREE_QUEUE=queue, FREEFREE_HEARTBEAT_SECONDS=0.5,
                 **_db_env(database_url), **env)
    serve, url = _serve(tmp_path, free_port(), e, "serve.log")
    return serve, url, _worker(tmp_path, e, "worker.log", concurrency=concurrency)


def _submit(url: str, path: Path) -> str:
    with httpx.Client(base_url=url, timeout=30) as c:
        r = c.post("/v1/jobs", json=upload_refs(c, path))
        assert r.status_code == 202, r.text
        return r.json()["id"]


def _held(log: Path, point: str, seen: int = 0, timeout: float = 120.0) -> int:
    """The pid of the next worker process that holds at ``point`` (after ``seen`` earlier holds there)."""
    t0 = time.monotonic()
    while True:
        found = re.findall(rf"holding at {point} \(pid (\d+)\)", log.read_text() if log.exists() else "")
        if len(found) > seen:
            return int(found[seen])
        assert time.monotonic() - t0 < timeout, log.read_text()[-3000:]
        time.sleep(0.05)


def _reduced_once(log: Path, jid: str) -> None:
    made = re.findall(rf"job {jid}: part (\w+) reduced and kept", log.read_text())
    assert sorted(made) == sorted(PARTS), made


def test_two_workers_reduce_the_parts_side_by_side_and_a_second_job_reuses_them(redis_env, database_url, tmp_path,
                                                                                   launcher):
    path, one_task = launcher
    serve, url, worker = _start(tmp_path, database_url)
    try:
        st = Store(tmp_path / "data", database_url)
        first = _submit(url, path)
        rec = _wait_all(st, [first], timeout=180)[first]
        assert rec["status"] == "succeeded" and rec["chunks"]["kind"] == "reductions", rec
        result = httpx.get(f"{url}/v1/jobs/{first}/result").json()
        assert [result["substructures"][p]["reused"] for p in PARTS] == [False, False]
        same(result, one_task)
        _reduced_once(tmp_path / "worker.log", first)
        second = _submit(url, path)
        assert _wait_all(st, [second], timeout=180)[second]["status"] == "succeeded"
        again = httpx.get(f"{url}/v1/jobs/{second}/result").json()
        assert [again["substructures"][p]["reused"] for p in PARTS] == [True, True]
        assert [again["substructures"][p]["key"] for p in PARTS] == [result["substructures"][p]["key"] for p in PARTS]
        same(again, one_task)
    finally:
        stop(serve)
        stop(worker)


def test_a_worker_killed_after_keeping_a_reduction_before_its_chunk_is_done(redis_env, database_url, tmp_path,
                                                                              launcher):
    """The pool process holds after its part's reduction is kept, before the chunk is marked done, and is
    SIGKILLed there: the chunk's message comes back, the redelivery takes the kept reduction (not made
    again), and the job ends on its first attempt with the one-task result."""
    path, one_task = launcher
    serve, url, worker = _start(tmp_path, database_url, FREEFREE_HOLD_AT="reduction-kept:4",
                                FREEFREE_STALE_AFTER_SECONDS=300)
    log = tmp_path / "worker.log"
    try:
        st = Store(tmp_path / "data", database_url)
        jid = _submit(url, path)
        os.kill(_held(log, "reduction-kept"), signal.SIGKILL)
        rec = _wait_all(st, [jid], timeout=180)[jid]
        assert rec["status"] == "succeeded" and rec["attempts"] == 1, rec
        assert "its earlier worker died; running it again" in log.read_text()
        _reduced_once(log, jid)
        result = httpx.get(f"{url}/v1/jobs/{jid}/result").json()
        assert [result["substructures"][p]["reused"] for p in PARTS] == [False, False]
        same(result, one_task)
        kept = Reductions(st)
        assert [kept.kept("local", result["substructures"][p]["key"]) is not None for p in PARTS] == [True, True]
    finally:
        stop(serve)
        stop(worker)


def test_a_worker_killed_after_every_part_is_done_before_the_result_is_written(redis_env, database_url, tmp_path,
                                                                                 launcher):
    """The process that finished the last chunk holds before assembling and is SIGKILLed: its heartbeat
    stops, the sweeper requeues the job, and the new attempt assembles from the kept reductions without
    reducing any part again."""
    path, one_task = launcher
    serve, url, worker = _start(tmp_path, database_url, FREEFREE_HOLD_AT="chunks-done:60",
                                FREEFREE_STALE_AFTER_SECONDS=3, FREEFREE_SWEEP_SECONDS=1)
    log = tmp_path / "worker.log"
    try:
        st = Store(tmp_path / "data", database_url)
        jid = _submit(url, path)
        os.kill(_held(log, "chunks-done"), signal.SIGKILL)
        assert st.result_path(jid) is None
        rec = _wait_all(st, [jid], timeout=180)[jid]
        assert rec["status"] == "succeeded" and rec["attempts"] == 2, rec
        _reduced_once(log, jid)
        result = httpx.get(f"{url}/v1/jobs/{jid}/result").json()
        assert [result["substructures"][p]["reused"] for p in PARTS] == [False, False]
        same(result, one_task)
    finally:
        stop(serve)
        stop(worker)
