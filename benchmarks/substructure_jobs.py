"""Benchmark: a substructures job on real workers: its parts reduced side by side on 1 and 2 workers, and a
second job that reuses every reduction. Prints a markdown table.

    python -m benchmarks.substructure_jobs [--example launcher|shell_campaign|shell_launcher]
                                           [--redis redis://127.0.0.1:6379/7]
                                           [--mesh N] [--repeat 3] [--threads N] [--case-tasks 1 4]

``--example launcher`` (the default): ``launcher_reduced.json`` of ``freefree example launcher`` (both parts, the
vehicle and the payload, reduced in the job: two chunk tasks, then the assembling task runs the analysis: 4 cases,
120 modes, a 400-point modal FRF). ``--example shell_campaign``: ``shell_campaign_prestress.json`` of ``freefree
example shell_campaign`` (the shell launcher's vehicle as three parts, LH2 tank, LOX tank and core, plus the
payload, all reduced in the job: four chunk tasks, the costliest first, then the analysis: the four prestress
cases, 180 modes, a 97-point modal FRF with the parts' viscous damping). ``--example shell_launcher``: the same
analysis on the one-vehicle form (``shell_launcher_prestress.json``: the vehicle and the payload reduced in the
job), what the campaign's cut is measured against. Starts its own processes on one fresh data directory and a
Redis broker: for each row a queue with its ``freefree serve`` and its workers (one, then two ``freefree worker
--concurrency 1``), all warmed up and kept running, the rows' jobs alternating so that both see the same machine
(``--threads``: the BLAS threads of each worker pool process, ``FREEFREE_WORKER_THREADS``, default 1 as the
worker's). Every measured pair of jobs runs under a principal of its own, so nothing is kept for its first job,
and its second job (the same spec again) finds what the first kept. A job's time is its record's created_at to
finished_at (queueing, the chunk messages, the join, the result written). ``--case-tasks``: the spec's
``case_tasks`` of each row (the cases split over that many tasks after the reductions; every value runs on 1
and 2 workers). Baseline: 1 worker with the first ``--case-tasks`` value (default: the spec's own), measured in
the same run. Also measured in this process (on the workers' threads): each part's reduction and the analysis
alone, where the time goes; and the load average when the jobs started (another process's load slows every
row).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.service_latency import Procs, drop_queue_keys, free_port  # noqa: E402
from cli.examples import write_launcher_job, write_shell_campaign_job, write_shell_launcher_job  # noqa: E402
from freefree_client import Client  # noqa: E402
from schemas.spec import parse_spec  # noqa: E402

# example -> (writes its spec into a folder for a fluid mesh, the default mesh, what the table names it by)
EXAMPLES = {"launcher": (lambda folder, mesh: write_launcher_job(folder, fluid_mesh=mesh)["reduced"], 3,
                         "launcher_reduced.json"),
            "shell_campaign": (lambda folder, mesh: write_shell_campaign_job(folder, fluid_mesh=mesh)["prestress"], 2,
                               "shell_campaign_prestress.json"),
            "shell_launcher": (lambda folder, mesh: write_shell_launcher_job(folder, fluid_mesh=mesh)["prestress"], 2,
                               "shell_launcher_prestress.json")}
FIRST, SECOND = "first job", "second job (reuses every part)"


def _seconds(rec: dict) -> float:
    t = [dt.datetime.fromisoformat(rec[k]) for k in ("created_at", "finished_at")]
    return (t[1] - t[0]).total_seconds()


def submit_and_wait(url: str, spec_path: Path, key: str, limit: float = 600) -> tuple[dict, dict]:
    """Upload the spec's files as the principal of ``key`` (freefree_client), submit, wait: (record, result)."""
    with Client(url, key) as client:
        job = client.submit(client.upload_spec(spec_path))
        rec = client.wait(job["id"], timeout=limit)
        if rec["status"] != "succeeded":
            raise RuntimeError(f"job {job['id']} {rec['status']}: {rec.get('error')}")
        return rec, client.result(job["id"])


def curves(result: dict) -> np.ndarray:
    """Every case's mode frequencies and FRF magnitudes, one vector (for the equality check)."""
    out = []
    for c in result["cases"]:
        out.append([m["frequency_hz"] for m in c["modes"]])
        out += [o["magnitude"] for o in c["frf"]["outputs"]]
    return np.concatenate([np.asarray(v, dtype=float) for v in out])


def with_case_tasks(spec_path: Path, values: list[int] | None) -> dict[int, Path]:
    """case_tasks -> a spec beside ``spec_path`` with that setting (None: the spec as written)."""
    spec = json.loads(spec_path.read_text())
    if values is None:
        return {spec.get("case_tasks", 1): spec_path}
    out = {}
    for n in dict.fromkeys(values):
        out[n] = spec_path.with_name(f"{spec_path.stem}.case_tasks{n}.json")
        out[n].write_text(json.dumps({**spec, "case_tasks": n}))
    return out


def parts_reduced(spec_path: Path) -> list[str]:
    """The names of the spec's parts reduced in the job, in the order of its chunks."""
    from jobs.translate import parts_reduced_in_job
    return list(parts_reduced_in_job(parse_spec(json.loads(spec_path.read_text()))))


def in_process(spec_path: Path, threads: int) -> dict[str, float]:
    """Seconds of each part's reduction and of the analysis with every reduction given (this process, on
    ``threads`` BLAS, MKL and OpenMP threads, as a worker pool process: MKL is loaded first, since a limit
    applies only to the libraries loaded when it is set)."""
    from threadpoolctl import threadpool_limits
    from freefree.factor import pardiso_available
    pardiso_available()
    from jobs.inputs import input_sha256, local_resolver
    from jobs.runners import run_job
    from jobs.translate import part_hashes, reduce_job_part, reduction_key
    spec, resolve = parse_spec(json.loads(spec_path.read_text())), local_resolver(spec_path.parent)
    out, parts = {}, {}
    with threadpool_limits(limits=threads):
        for name in parts_reduced(spec_path):
            t0 = time.perf_counter()
            key = reduction_key(spec, name, part_hashes(spec, name, input_sha256(spec, resolve)))
            parts[key] = reduce_job_part(spec, resolve, name)
            out[f"reduce {name}"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_job(spec, resolve, reduce=lambda key, fresh: (parts[key], True))
        out["analysis (reductions given)"] = time.perf_counter() - t0
    return out


def _ready(url: str, limit: float = 60) -> None:
    t0 = time.monotonic()
    while True:
        try:
            if httpx.get(url + "/readyz", timeout=5).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() - t0 > limit:
            raise TimeoutError(f"freefree serve at {url} not ready in {limit} s")
        time.sleep(0.2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--example", choices=sorted(EXAMPLES), default="launcher")
    ap.add_argument("--redis", default="redis://127.0.0.1:6379/7")
    ap.add_argument("--mesh", type=int, default=None, help="the example's fluid mesh (freefree example --mesh; "
                    "default: the example's)")
    ap.add_argument("--repeat", type=int, default=3, help="jobs per row (the median is printed)")
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads of each worker pool process "
                    "(FREEFREE_WORKER_THREADS; default %(default)s)")
    ap.add_argument("--case-tasks", type=int, nargs="+", default=None, help="the spec's case_tasks, one set of "
                    "rows each (default: the spec's own)")
    args = ap.parse_args()
    write, default_mesh, label = EXAMPLES[args.example]
    mesh = args.mesh or default_mesh
    root = Path(tempfile.mkdtemp(prefix="freefree-subjobs-"))
    spec_path = write(root / args.example, mesh)
    parts = parts_reduced(spec_path)
    specs = with_case_tasks(spec_path, args.case_tasks)
    principals = [f"p{i}" for i in range(2 * args.repeat * len(specs) + 4)]
    base_env = {**{k: v for k, v in os.environ.items() if not k.startswith("FREEFREE_")},
                "PYTHONPATH": str(REPO), "FREEFREE_BROKER_URL": args.redis,
                "FREEFREE_API_KEYS": ",".join(f"{p}:key-{p}" for p in principals)}
    rows: dict[tuple[int, int, str], list[float]] = {}
    results: dict[tuple[int, int, str], dict] = {}
    groups: list[tuple[int, str]] = []              # (workers, the API that feeds them)
    started: list[Procs] = []
    load: list[float] = []
    queues: list[str] = []
    try:
        # one queue per row, each with its own API process and its workers (freefree worker --concurrency 1,
        # FREEFREE_WORKER_THREADS each), all warm and all on one data directory; the rows' jobs alternate, so
        # both see the same machine
        for workers in (1, 2):
            queues.append(f"freefree-bench-{workers}-{uuid.uuid4().hex[:8]}")
            env = {**base_env, "FREEFREE_QUEUE": queues[-1],
                   "FREEFREE_WORKER_THREADS": str(args.threads)}
            procs, port = Procs(root, env), free_port()
            started.append(procs)
            procs.start(f"serve{workers}", "serve", "--port", str(port), "--data-dir", str(root / "data"))
            for w in range(workers):
                procs.start(f"worker{workers}{'ab'[w]}", "worker", "--data-dir", str(root / "data"), "--concurrency",
                            "1")
            _ready(f"http://127.0.0.1:{port}")
            url = f"http://127.0.0.1:{port}"
            for _ in range(2):                                     # warm-up: imports in every pool process
                submit_and_wait(url, spec_path, f"key-{principals.pop()}")
            groups.append((workers, url))
        keys = iter(f"key-{p}" for p in principals)
        for _ in range(args.repeat):
            for tasks, path in specs.items():
                for workers, url in groups:
                    key = next(keys)
                    load.append(os.getloadavg()[0])
                    rec, first = submit_and_wait(url, path, key)
                    assert not any(first["substructures"][p]["reused"] for p in parts)
                    rows.setdefault((workers, tasks, FIRST), []).append(_seconds(rec))
                    rec, again = submit_and_wait(url, path, key)
                    assert all(again["substructures"][p]["reused"] for p in parts)
                    rows.setdefault((workers, tasks, SECOND), []).append(_seconds(rec))
                    results.setdefault((workers, tasks, FIRST), first)
                    results.setdefault((workers, tasks, SECOND), again)
    finally:
        for procs in started:
            procs.stop_all()
        drop_queue_keys(args.redis, queues)
    local = in_process(spec_path, args.threads)
    first_tasks = next(iter(specs))
    base = statistics.median(rows[(1, first_tasks, FIRST)])
    print(f"{label} (fluid mesh {mesh}; {len(parts)} parts reduced in the job: {', '.join(parts)}), median of "
          f"{args.repeat} jobs per row, the rows' jobs alternating, {args.threads} BLAS thread(s) per worker pool "
          f"process; load average at the jobs' start {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores\n")
    print(f"| workers | case_tasks | job | seconds | vs 1 worker, case_tasks {first_tasks}, first job | "
          "vs the same case_tasks on 1 worker |")
    print("|---|---|---|---|---|---|")
    for (workers, tasks, what), secs in sorted(rows.items()):
        med = statistics.median(secs)
        same_tasks = statistics.median(rows[(1, tasks, what)])
        print(f"| {workers} | {tasks} | {what} | {med:.2f} | {med / base:.2f}x | {med / same_tasks:.2f}x |")
    for tasks in specs:
        for workers in (1, 2):
            ratio = statistics.median(rows[(workers, tasks, SECOND)]) / statistics.median(
                rows[(workers, tasks, FIRST)])
            print(f"\ncase_tasks {tasks}, second job / first job, {workers} worker{'s' if workers > 1 else ''}: "
                  f"{ratio:.2f}x", end="")
    print()
    ref = curves(results[(1, first_tasks, FIRST)])
    for (workers, tasks, what), res in results.items():
        d = np.abs(curves(res) - ref).max() / np.abs(ref).max()
        print(f"result ({workers} worker{'s' if workers > 1 else ''}, case_tasks {tasks}, {what}) vs 1 worker, "
              f"case_tasks {first_tasks}, first job: largest relative difference {d:.1e}")
    print("\nin this process: " + ", ".join(f"{k} {v:.2f} s" for k, v in local.items()))
    shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
