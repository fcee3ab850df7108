"""The shell launcher's campaign (``freefree example shell_campaign``: the vehicle as three parts plus the payload,
all reduced in the job) on real workers (a real Redis, ``freefree serve`` and ``freefree worker``): the first job
reduces each of its four parts in a chunk of its own and equals the one-task run; the campaign's other job (the
control comparison: another spec, the same parts) reuses all four reductions and equals its one-task run."""
from __future__ import annotations

import json
import re
from pathlib import Path

import httpx
import pytest

from cli.examples import write_shell_campaign_job
from jobs.store import Store
from tests.jobs.test_reductions import same
from tests.service.conftest import stop
from tests.service.test_api import local_result
from tests.service.test_crashes import _wait_all
from tests.service.test_parallel_reductions import _start, _submit

pytestmark = [pytest.mark.service, pytest.mark.slow, pytest.mark.timeout(300)]
PARTS = ["LH2 tank", "LOX tank", "core", "payload"]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    """Both campaign specs with a coarse FRF, each with its one-task result (``freefree run``'s code path)."""
    paths = write_shell_campaign_job(tmp_path_factory.mktemp("campaign"))
    out = {}
    for kind, path in paths.items():
        spec = json.loads(path.read_text())
        spec["frf"]["frequencies"].update(count=20, points_per_mode=1)
        path.write_text(json.dumps(spec))
        out[kind] = path, local_result(path)
    return out


def _result(url: str, job_id: str) -> dict:
    return httpx.get(f"{url}/v1/jobs/{job_id}/result", timeout=30).json()


def test_each_part_in_its_own_chunk_and_the_campaigns_next_job_reuses_them_all(redis_env, database_url, tmp_path,
                                                                              campaign):
    serve, url, worker = _start(tmp_path, database_url)
    try:
        st = Store(tmp_path / "data", database_url)
        path, one_task = campaign["prestress"]
        first = _submit(url, path)
        rec = _wait_all(st, [first], timeout=240)[first]
        assert rec["status"] == "succeeded", rec
        assert rec["chunks"]["kind"] == "reductions" and rec["chunks"]["of"] == len(PARTS), rec["chunks"]
        made = re.findall(rf"job {first}: part (.+?) reduced and kept", (tmp_path / "worker.log").read_text())
        assert sorted(made) == sorted(PARTS), made                     # one chunk per part, each reduced once
        result = _result(url, first)
        assert [result["substructures"][p]["reused"] for p in PARTS] == [False] * len(PARTS)
        same(result, one_task)

        path, one_task = campaign["control"]
        second = _submit(url, path)
        assert _wait_all(st, [second], timeout=240)[second]["status"] == "succeeded"
        again = _result(url, second)
        assert [again["substructures"][p]["reused"] for p in PARTS] == [True] * len(PARTS)
        assert [again["substructures"][p]["key"] for p in PARTS] == [result["substructures"][p]["key"] for p in PARTS]
        assert f"job {second}: part" not in (tmp_path / "worker.log").read_text()      # nothing reduced again
        same(again, one_task)
    finally:
        stop(serve)
        stop(worker)
