"""``freefree_client`` against a real ``freefree serve`` (embedded broker and worker): uploads skipped by
sha256, one job per Idempotency-Key, waiting by events and by long-poll, retries on 503 and lost
connections (faults injected in the client's transport, requests otherwise real)."""
from __future__ import annotations

import httpx
import pytest

from freefree_client import Client

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]


class Faulty(httpx.BaseTransport):
    """Real HTTP, with faults: ``fail`` lists what the next requests get instead of an answer (an int: that
    status with Retry-After 0; "connect": a connection error); ``refuse`` paths answer 404; every request
    is logged as (method, path)."""

    def __init__(self):
        self.real = httpx.HTTPTransport()
        self.fail: list = []
        self.refuse: tuple[str, ...] = ()
        self.log: list[tuple[str, str]] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.log.append((request.method, request.url.path))
        if self.fail:
            what = self.fail.pop(0)
            if what == "connect":
                raise httpx.ConnectError("injected", request=request)
            return httpx.Response(what, headers={"Retry-After": "0"},
                                  json={"code": "unavailable", "message": "injected"})
        if request.url.path.endswith(self.refuse) and self.refuse:
            return httpx.Response(404, json={"code": "not_found", "message": "injected"})
        return self.real.handle_request(request)

    def close(self):
        self.real.close()


@pytest.fixture
def faulty(serve_embedded):
    t = Faulty()
    with Client(serve_embedded["url"], transport=t, backoff=0.01) as c:
        yield c, t


def test_a_second_upload_of_a_stored_file_makes_no_post(faulty, beam_spec):
    c, t = faulty
    first = c.upload_spec(beam_spec)
    posts = [p for m, p in t.log if m == "POST"]
    assert posts and all(p == "/v1/matrices" for p in posts)
    with Client(c.http.base_url.__str__(), transport=t) as fresh:           # knows nothing: pages the listing
        t.log.clear()
        again = fresh.upload_spec(beam_spec)
    assert ("GET", "/v1/matrices") in t.log and not [p for m, p in t.log if m == "POST"]
    assert again == first


def test_one_idempotency_key_gives_one_job_and_wait_follows_events(faulty, beam_spec):
    c, t = faulty
    spec = c.upload_spec(beam_spec)
    a, b = c.submit(spec, idempotency_key="campaign-1"), c.submit(spec, idempotency_key="campaign-1")
    assert a["id"] == b["id"]
    t.log.clear()
    seen = []
    job = c.wait(a["id"], timeout=120, on_update=seen.append)
    assert job["status"] == "succeeded" and seen[-1] == job
    assert [p for _, p in t.log] == [f"/v1/jobs/{a['id']}/events"]          # the stream alone, no polling
    assert {x["name"] for x in c.result(a["id"])["cases"]} >= {"dead-controlled"}


def test_wait_falls_back_to_long_poll_without_events(faulty, beam_spec):
    c, t = faulty
    job = c.submit(c.upload_spec(beam_spec))
    t.refuse = ("/events",)
    t.log.clear()
    done = c.wait(job["id"], timeout=120)
    assert done["status"] == "succeeded"
    assert t.log[0] == ("GET", f"/v1/jobs/{job['id']}/events")
    assert ("GET", f"/v1/jobs/{job['id']}") in t.log[1:]


def test_503_and_a_lost_connection_are_retried(faulty, beam_spec):
    c, t = faulty
    spec = c.upload_spec(beam_spec)
    t.fail = [503, "connect", 503]
    job = c.submit(spec, idempotency_key="retried")
    assert not t.fail and [p for _, p in t.log[-4:]] == ["/v1/jobs"] * 4
    assert c.submit(spec, idempotency_key="retried")["id"] == job["id"]      # the retries made one job
    t.fail = [503]
    assert c.job(job["id"])["id"] == job["id"]
    c.retries = 1
    t.fail = [503, 503]
    with pytest.raises(Exception) as err:
        c.job(job["id"])
    assert getattr(err.value, "status", None) == 503


def test_the_campaign_example_runs_as_in_the_readme(serve_embedded, tmp_path):
    import subprocess
    import sys

    from tests.service.conftest import REPO, base_env
    run = [sys.executable, "examples/campaign.py", "--server", serve_embedded["url"], "--workdir", str(tmp_path)]
    p = subprocess.run(run, cwd=REPO, env=base_env(), capture_output=True, text=True, timeout=170)
    assert p.returncode == 0, p.stdout + p.stderr
    table = {ln.split()[0]: ln.split()[1:] for ln in p.stdout.splitlines()[1:4]}
    assert table["dead-controlled"][:4] == ["succeeded", "0.00", "0.00", "31.88"], p.stdout
    assert table["unloaded"][3] == "35.61" and table["dead"][0] == "succeeded"
    again = subprocess.run(run, cwd=REPO, env=base_env(), capture_output=True, text=True, timeout=170)
    assert again.stdout.splitlines()[-1] == p.stdout.splitlines()[-1]        # the same jobs (Idempotency-Key)
    readme = (REPO / "README.md").read_text().split("`python examples/campaign.py --server $S` prints\n\n```\n")[1]
    assert readme.split("```")[0].splitlines() == p.stdout.splitlines()[:4], p.stdout
