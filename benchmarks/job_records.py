"""The record store at 100 and at 100,000 job records: ``GET /v1/jobs?limit=50``, a submission under a
concurrency limit (the active-job count is read) and one sweep. Prints a markdown table with the ratio.

    python -m benchmarks.job_records [--database-url postgresql+psycopg://...] [--repeat 30]

The records are created through the store (:meth:`jobs.store.Store.import_jobs`, batches of 5,000), all of
one owner (the worst case for that owner's listing and count), 10 of them running. The API runs in process
(Starlette's TestClient) on the embedded broker; the submission is the beam example's.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

BATCH = 5000
RUNNING = 10          # the same running jobs at every size: a sweep reads those, never the finished ones


def _records(n: int, owner: str):
    from jobs.store import new_id, new_record
    for i in range(n):
        rec = new_record(owner, {"name": f"job {i}", "cases": [{"name": "a"}]}, new_id("job"))
        rec.update(status="running" if i < RUNNING else "succeeded", outbox=None, attempts=1,
                   started_at=rec["created_at"], finished_at=rec["created_at"], heartbeat_at=rec["created_at"])
        yield rec


def _fill(st, n: int, owner: str) -> float:
    t0, batch = time.perf_counter(), []
    for rec in _records(n, owner):
        batch.append(rec)
        if len(batch) == BATCH:
            st.import_jobs(batch)
            batch = []
    st.import_jobs(batch)
    return time.perf_counter() - t0


def _median_ms(fn, repeat: int) -> float:
    fn()                                       # warm
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def measure(n: int, database_url, repeat: int) -> dict[str, float]:
    from fastapi.testclient import TestClient

    from cli.validate import write_beam_example
    from jobs.settings import Settings
    from service.main import create_app
    from tests.service.test_api import upload_spec
    from jobs.sweep import sweep_stale
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        settings = Settings(_env_file=None, broker_url=None, data_dir=root / "data", database_url=database_url,
                            max_concurrent_jobs=10 ** 9)
        app = create_app(settings)
        st = app.state.store
        fill_s = _fill(st, n, "local")
        with TestClient(app) as c:
            spec = upload_spec(c, write_beam_example(root / "example"))

            def listing():
                r = c.get("/v1/jobs", params={"limit": 50})
                assert r.status_code == 200 and len(r.json()["jobs"]) == 50, r.text
            def submit():
                r = c.post("/v1/jobs", json=spec)
                assert r.status_code == 202, r.text
            def sweep():
                sweep_stale(st, stale_after=1e9, max_attempts=3, enqueue=lambda j: None, resend_after=1e9)
            out = {"fill (s)": fill_s, "GET /v1/jobs?limit=50 (ms)": _median_ms(listing, repeat),
                   "POST /v1/jobs, concurrency limit on (ms)": _median_ms(submit, repeat),
                   "one sweep (ms)": _median_ms(sweep, repeat)}
        if database_url is not None:             # leave the shared database as it was
            from sqlalchemy import delete
            from jobs import tables
            with st.db.writing() as conn:
                conn.execute(delete(tables.jobs))
                conn.execute(delete(tables.matrices))
        return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database-url", default=None, help="default: SQLite in a temporary data directory")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--sizes", default="100,100000")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = {n: measure(n, args.database_url, args.repeat) for n in sizes}
    backend = "SQLite" if args.database_url is None else args.database_url.split(":", 1)[0]
    print(f"\n| {backend}, median of {args.repeat} | " + " | ".join(f"{n:,} records" for n in sizes)
          + f" | ratio {sizes[-1]:,} / {sizes[0]:,} |")
    print("|---|" + "---:|" * (len(sizes) + 1))
    for key in rows[sizes[0]]:
        vals = [rows[n][key] for n in sizes]
        ratio = "" if key.startswith("fill") else f"{vals[-1] / vals[0]:.2f}"
        print(f"| {key} | " + " | ".join(f"{v:.2f}" for v in vals) + f" | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
