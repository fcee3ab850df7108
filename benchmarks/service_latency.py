"""Service speed on loopback: submit and status-poll latency under concurrent clients, small-job throughput
with 1 and 2 workers, upload throughput for a 500 MB matrix. Prints a markdown table.

    python -m benchmarks.service_latency [--redis redis://127.0.0.1:6379/7] [--clients 50] [--jobs 40]

Starts its own ``freefree serve`` (Redis broker, a fresh queue and data directory) and ``freefree worker``
processes, stops them at the end (also on error or Ctrl-C), and bounds every phase in time.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Procs:
    def __init__(self, root: Path, env: dict):
        self.root, self.env, self.procs = root, env, []

    def start(self, name: str, *args: str) -> subprocess.Popen:
        log = open(self.root / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "cli.main", *args], cwd=REPO, env=self.env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        self.procs.append(p)
        return p

    def stop_all(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in reversed(self.procs):
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                pass
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def drop_queue_keys(redis_url: str, queues: list[str]) -> None:
    """Remove what the benchmark's queues left in Redis: each queue's list and the bindings kombu records
    for it (``_kombu.binding.<queue>``, ``_kombu.binding_permanent.<queue>``)."""
    import redis
    rds = redis.Redis.from_url(redis_url)
    for q in queues:
        rds.delete(q, f"_kombu.binding.{q}", f"_kombu.binding_permanent.{q}")


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q / 100 * (len(xs) - 1))))]


def upload(client: httpx.Client, path: Path) -> dict:
    with open(path, "rb") as f:
        r = client.post("/v1/matrices", files={"file": (path.name, f)})
    r.raise_for_status()
    return r.json()["matrices"][0]


def beam_spec_ids(client: httpx.Client, folder: Path) -> dict:
    from cli.validate import write_beam_example
    spec_path = write_beam_example(folder)
    spec = json.loads(spec_path.read_text())
    m = spec["model"]
    for key in ("dof_table", "mass", "stiffness"):
        m[key] = {"id": upload(client, spec_path.parent / m[key]["path"])["id"]}
    m["geometric_stiffness"] = {k: {"id": upload(client, spec_path.parent / v["path"])["id"]}
                                for k, v in m["geometric_stiffness"].items()}
    return spec


async def latency(url: str, spec: dict, clients: int, per_client: int):
    """``clients`` concurrent clients: each submits ``per_client`` jobs, then polls their status."""
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, timeout=30, limits=limits) as c:
        submit, poll, ids = [], [], []

        async def one_submitter():
            for _ in range(per_client):
                t0 = time.perf_counter()
                r = await c.post("/v1/jobs", json=spec)
                submit.append(time.perf_counter() - t0)
                assert r.status_code == 202 and r.json()["status"] == "queued", r.text
                ids.append(r.json()["id"])

        w0 = time.perf_counter()
        await asyncio.gather(*(one_submitter() for _ in range(clients)))
        walls = [time.perf_counter() - w0]

        async def one_poller(k: int):
            for j in range(per_client * 2):
                jid = ids[(k * per_client + j) % len(ids)]
                t0 = time.perf_counter()
                r = await c.get(f"/v1/jobs/{jid}")
                poll.append(time.perf_counter() - t0)
                assert r.status_code == 200, r.text

        w0 = time.perf_counter()
        await asyncio.gather(*(one_poller(k) for k in range(clients)))
        walls.append(time.perf_counter() - w0)

        async def one_health():           # the floor: uvicorn + FastAPI + the httpx clients, no freefree code
            for _ in range(per_client * 2):
                t0 = time.perf_counter()
                (await c.get("/healthz")).raise_for_status()
                health.append(time.perf_counter() - t0)
        health = []
        w0 = time.perf_counter()
        await asyncio.gather(*(one_health() for _ in range(clients)))
        walls.append(time.perf_counter() - w0)
    return submit, poll, ids, walls, health


def throughput(client: httpx.Client, spec: dict, n: int, limit: float) -> float:
    """Submit n small jobs at once; jobs per second until the last one has finished."""
    t0 = time.perf_counter()
    ids = [client.post("/v1/jobs", json=spec).json()["id"] for _ in range(n)]
    pending = set(ids)
    while pending:
        if time.perf_counter() - t0 > limit:
            raise SystemExit(f"throughput: {len(pending)} of {n} jobs unfinished after {limit} s")
        for jid in list(pending):
            st = client.get(f"/v1/jobs/{jid}").json()["status"]
            if st in ("succeeded", "failed", "cancelled"):
                assert st == "succeeded", client.get(f"/v1/jobs/{jid}").json()
                pending.discard(jid)
        time.sleep(0.05)
    return n / (time.perf_counter() - t0)


def wait_worker(client: httpx.Client, spec: dict, limit: float = 60) -> None:
    """A warm-up job: returns once a worker has run one."""
    jid = client.post("/v1/jobs", json=spec).json()["id"]
    t0 = time.monotonic()
    while client.get(f"/v1/jobs/{jid}", params={"wait": 5}).json()["status"] != "succeeded":
        if time.monotonic() - t0 > limit:
            raise SystemExit("no worker ran the warm-up job")


def write_npy(path: Path, mbytes: int) -> int:
    n = int((mbytes * 1e6 / 8) ** 0.5)
    u = np.arange(1.0, n + 1.0)
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": (n, n)})
        for i in range(0, n, 256):
            f.write((u[i:i + 256, None] + u[None, :]).tobytes())
    return path.stat().st_size


def stream_upload(url: str, path: Path) -> httpx.Response:
    boundary = "bench-" + uuid.uuid4().hex

    def body():
        yield (f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{path.name}"\r\n\r\n').encode()
        with open(path, "rb") as f:
            while block := f.read(1 << 20):
                yield block
        yield f"\r\n--{boundary}--\r\n".encode()
    return httpx.post(url + "/v1/matrices", content=body(), timeout=httpx.Timeout(60, read=600),
                      headers={"content-type": f"multipart/form-data; boundary={boundary}"})


def vm_hwm_mib(pid: int) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--redis", default="redis://127.0.0.1:6379/7")
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--per-client", type=int, default=4, help="jobs submitted per client (polls: twice that)")
    ap.add_argument("--jobs", type=int, default=40, help="small jobs per throughput run")
    ap.add_argument("--upload-mb", type=int, default=500)
    ap.add_argument("--time-limit", type=float, default=240, help="seconds per phase")
    a = ap.parse_args()

    root = Path(tempfile.mkdtemp(prefix="freefree-bench-"))
    queue = f"freefree-bench-{uuid.uuid4().hex[:8]}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FREEFREE_")}
    env.update(PYTHONPATH=str(REPO) + os.pathsep + env.get("PYTHONPATH", ""), FREEFREE_BROKER_URL=a.redis,
               FREEFREE_QUEUE=queue, FREEFREE_DATA_DIR=str(root / "data"))
    procs = Procs(root, env)
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    rows = []
    import redis
    rds = redis.Redis.from_url(a.redis)
    try:
        server = procs.start("serve", "serve", "--port", str(port))
        t0 = time.monotonic()
        while True:
            try:
                if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if server.poll() is not None or time.monotonic() - t0 > 30:
                raise SystemExit("server did not start: " + (root / "serve.log").read_text()[-2000:])
            time.sleep(0.1)
        with httpx.Client(base_url=url, timeout=60) as c:
            spec = beam_spec_ids(c, root / "example")

            # 1. latency, no worker consuming yet (the queue fills; it is purged afterwards)
            submit, poll, ids, walls, health = asyncio.run(asyncio.wait_for(
                latency(url, spec, a.clients, a.per_client), a.time_limit))
            rows.append((f"submit → queued (POST /v1/jobs, 202), {a.clients} concurrent clients",
                         f"p50 {1e3 * pct(submit, 50):.1f} ms, p99 {1e3 * pct(submit, 99):.1f} ms "
                         f"({len(submit)} requests, {len(submit) / walls[0]:.0f} req/s)"))
            rows.append((f"status poll (GET /v1/jobs/{{id}}), {a.clients} concurrent clients",
                         f"p50 {1e3 * pct(poll, 50):.1f} ms, p99 {1e3 * pct(poll, 99):.1f} ms "
                         f"({len(poll)} requests, {len(poll) / walls[1]:.0f} req/s)"))
            rows.append((f"baseline GET /healthz, {a.clients} concurrent clients",
                         f"p50 {1e3 * pct(health, 50):.1f} ms, p99 {1e3 * pct(health, 99):.1f} ms "
                         f"({len(health)} requests, {len(health) / walls[2]:.0f} req/s)"))
            for jid in ids:
                c.post(f"/v1/jobs/{jid}/cancel")
            rds.delete(queue)

            # 2. throughput of small jobs (beam benchmark 1: 22 DOF, 3 cases)
            for n_workers in (1, 2):
                while len(procs.procs) - 1 < n_workers:
                    procs.start(f"worker{len(procs.procs)}", "worker", "--concurrency", "1")
                wait_worker(c, spec)
                if n_workers == 2:
                    wait_worker(c, spec)
                jps = throughput(c, spec, a.jobs, a.time_limit)
                rows.append((f"small-job throughput, {n_workers} worker{'s' if n_workers > 1 else ''} "
                             f"(concurrency 1 each), {a.jobs} jobs", f"{jps:.1f} jobs/s"))

            # 3. upload throughput
            big = root / "big.npy"
            size = write_npy(big, a.upload_mb)
            t0 = time.perf_counter()
            r = stream_upload(url, big)
            dt = time.perf_counter() - t0
            assert r.status_code == 201, r.text
            rows.append((f"upload of a {size / 1e6:.0f} MB dense .npy (stream, hash, inspect, store)",
                         f"{dt:.1f} s, {size / 1e6 / dt:.0f} MB/s; server peak RSS {vm_hwm_mib(server.pid):.0f} MiB"))
    finally:
        procs.stop_all()
        drop_queue_keys(a.redis, [queue])
        shutil.rmtree(root, ignore_errors=True)
    cpus = os.cpu_count()
    print(f"\nfreefree service on loopback ({cpus} CPUs, Redis broker {a.redis})\n")
    print("| measure | result |\n|---|---|")
    for k, v in rows:
        print(f"| {k} | {v} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
