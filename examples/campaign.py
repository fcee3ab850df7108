"""A campaign with freefree_client: one vehicle (the beam of benchmark 1), its load cases submitted as
separate jobs, the first frequencies gathered into one table.

    python examples/campaign.py --server http://127.0.0.1:8000 [--api-key KEY] [--workdir DIR]

The vehicle's files are uploaded once (a second run finds them stored, by sha256, and sends nothing);
each job has an Idempotency-Key derived from the campaign and the case, so a rerun returns the same jobs.
"""
from __future__ import annotations

import argparse
import copy
import json
import tempfile
from pathlib import Path

from cli.validate import write_beam_example
from freefree_client import Client


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--server", default="http://127.0.0.1:8000")
    ap.add_argument("--api-key")
    ap.add_argument("--workdir", default=None, help="where the vehicle's files are written (default: a temp dir)")
    ap.add_argument("--campaign", default="beam-campaign-1")
    args = ap.parse_args(argv)
    spec_path = write_beam_example(Path(args.workdir or tempfile.mkdtemp()) / "vehicle")
    with Client(args.server, args.api_key) as c:
        vehicle = c.upload_spec(spec_path)                 # {"path": ...} -> {"id": ...}, stored files skipped
        jobs = {}
        for case in vehicle["cases"]:                      # one job per load case
            spec = copy.deepcopy(vehicle)
            spec.update(name=f"{args.campaign} {case['name']}", cases=[case])
            jobs[case["name"]] = c.submit(spec, idempotency_key=f"{args.campaign}/{case['name']}")["id"]
        rows = []
        for name, jid in jobs.items():
            job = c.wait(jid, timeout=600)
            if job["status"] != "succeeded":
                rows.append((name, job["status"], []))
                continue
            (case,) = c.result(jid)["cases"]
            rows.append((name, job["status"], [m["frequency_hz"] for m in case["modes"]][:6]))
    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  status     " + "  ".join(f"f{i + 1} [Hz]" for i in range(6)))
    for name, status, freqs in rows:
        print(f"{name:<{width}}  {status:<9}  " + "  ".join(f"{f:7.2f}" for f in freqs))
    print(json.dumps({"jobs": jobs}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
