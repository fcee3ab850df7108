"""An analysis job's cases split over worker tasks after its parts' reductions (two stages), on real
workers (a real Redis, ``freefree serve`` and ``freefree worker`` processes): two workers give the one-task
result, and a worker process SIGKILLed inside each crash window of the step from one stage to the next (the
last reduction done but the case tasks not recorded; the case tasks recorded but their messages not sent;
inside a case task) still ends the job with the same result, each part reduced once."""
from __future__ import annotations

import os
import signal
from pathlib import Path

import httpx
import pytest

from jobs.store import Store
from tests.jobs.test_reductions import same
from tests.service.test_crashes import _wait_all
from tests.service.test_parallel_reductions import PARTS, _held, _reduced_once, _start, _submit, coarse_launcher
from tests.service.conftest import stop

pytestmark = [pytest.mark.service, pytest.mark.slow, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def launcher(tmp_path_factory) -> tuple[Path, dict]:
    """launcher_reduced.json with a coarse FRF and its four cases in two tasks, and its one-task result."""
    return coarse_launcher(tmp_path_factory.mktemp("launcher"), case_tasks=2)


def _check(url: str, st: Store, jid: str, one_task: dict, log: Path, attempts: int) -> None:
    rec = _wait_all(st, [jid], timeout=180)[jid]
    assert rec["status"] == "succeeded" and rec["attempts"] == attempts, rec
    assert rec["chunks"]["kind"] == "cases" and rec["chunks"]["of"] == 2, rec["chunks"]
    _reduced_once(log, jid)
    result = httpx.get(f"{url}/v1/jobs/{jid}/result").json()
    assert [result["substructures"][p]["reused"] for p in PARTS] == [False, False]
    assert result["provenance"]["case_tasks"] == 2
    same(result, one_task)


def test_two_workers_reduce_then_split_the_cases_and_give_the_one_task_result(redis_env, database_url, tmp_path,
                                                                              launcher):
    path, one_task = launcher
    serve, url, worker = _start(tmp_path, database_url)
    try:
        jid = _submit(url, path)
        _check(url, Store(tmp_path / "data", database_url), jid, one_task, tmp_path / "worker.log", attempts=1)
        assert "2 reductions chunks done; sending 2 cases chunks" in (tmp_path / "worker.log").read_text()
    finally:
        stop(serve)
        stop(worker)


@pytest.mark.parametrize("point,seen,env,attempts", [
    # the last reduction done, the case tasks not recorded: its heartbeat stops, the sweeper requeues the job
    # and the new attempt records and sends them
    ("stage-ending", 0, dict(FREEFREE_STALE_AFTER_SECONDS=3, FREEFREE_SWEEP_SECONDS=1), 2),
    # the case tasks recorded, their messages not sent: the killed chunk's message comes back, finds the
    # job in the case stage and sends its case tasks (long before the sweeper's chunk wait would)
    ("stage-recorded", 0, dict(FREEFREE_CHUNK_WAIT_SECONDS=600, FREEFREE_SWEEP_SECONDS=1,
                               FREEFREE_STALE_AFTER_SECONDS=300), 1),
    # inside a case task (the third chunk claimed): its message comes back and runs again at once
    ("chunk-claimed", 2, dict(FREEFREE_STALE_AFTER_SECONDS=300), 1),
], ids=["reductions-done", "cases-recorded", "in-a-case-task"])
def test_a_worker_killed_between_the_stages(redis_env, database_url, tmp_path, launcher, point, seen, env, attempts):
    path, one_task = launcher
    # a hold long enough to be killed in, short where a later delivery passes the same point again
    serve, url, worker = _start(tmp_path, database_url, FREEFREE_HOLD_AT=f"{point}:{5 if seen == 0 else 3}", **env)
    log = tmp_path / "worker.log"
    try:
        st = Store(tmp_path / "data", database_url)
        jid = _submit(url, path)
        os.kill(_held(log, point, seen), signal.SIGKILL)
        assert st.result_path(jid) is None
        _check(url, st, jid, one_task, log, attempts)
        if point == "stage-recorded":
            assert f"job {jid}: a chunk message of an ended stage; sending the cases chunks not started" in \
                log.read_text()
            assert "waited past" not in (tmp_path / "serve.log").read_text()
    finally:
        stop(serve)
        stop(worker)
