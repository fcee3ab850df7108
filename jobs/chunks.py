"""A direct frequency response split into chunks of the frequency grid, solved by separate worker tasks:
how many chunks a job has, which of them still wait for a worker, and the join of their partial results."""
from __future__ import annotations

import datetime as _dt

import numpy as np

from freefree import frf
from jobs.clock import parse_time
from schemas.spec import JobSpec


def frf_chunks_of(spec: JobSpec) -> int:
    """How many worker tasks the job's frequency response is split into (1: the job runs as one task)."""
    return spec.frf.chunks if spec.frf is not None and spec.frf.method == "direct" else 1


def chunks_waiting(rec: dict) -> bool:
    """A job split into frequency-response chunks with some chunk not started yet: it waits in the queue
    for a worker (as a queued job does), and nobody beats for it until that chunk starts."""
    chunks = rec.get("chunks") or {}
    if "started" not in chunks:
        return False
    return len(set(chunks["started"]) | set(chunks.get("done", []))) < int(chunks.get("of", 0))


def chunks_overdue(rec: dict, wait_limit: float) -> bool:
    """Chunks still waiting ``wait_limit`` seconds after they were sent: one may have been lost (a send that
    failed half-way, a broker restart without persistence), so they are sent again."""
    if rec.get("status") != "running" or not chunks_waiting(rec):
        return False
    sent = parse_time(rec["chunks"].get("dispatched_at"))
    return sent is not None and (_dt.datetime.now(_dt.timezone.utc) - sent).total_seconds() > wait_limit



def join_chunks(partials: list[dict]) -> dict:
    """One result from the partial results of the chunks of a direct FRF (any order): the frequency axis
    and every curve concatenated, peaks and the comparison block recomputed. Each frequency is solved on
    its own, so the joined result equals a single-task run."""
    parts = sorted(partials, key=lambda r: r["partial"]["chunk"])
    n = parts[0]["partial"]["of"]
    if [p["partial"]["chunk"] for p in parts] != list(range(n)):
        raise ValueError(f"join_chunks: expected chunks 0..{n - 1}, got {[p['partial']['chunk'] for p in parts]}")
    joined = {k: v for k, v in parts[0].items() if k != "partial"}
    cases = []
    for ci, case in enumerate(parts[0]["cases"]):
        blocks = [p["cases"][ci]["frf"] for p in parts]
        freqs = np.concatenate([b["frequency_hz"] for b in blocks])
        curves = []
        for oi, first in enumerate(blocks[0]["outputs"]):
            values = np.concatenate([np.asarray(b["outputs"][oi]["real"]) + 1j * np.asarray(b["outputs"][oi]["imag"])
                                     for b in blocks])
            curves.append(frf.curve(first["name"], first["quantity"], freqs, values, first.get("unit", "")))
        block = dict(blocks[0], frequency_hz=freqs.tolist(), outputs=curves)
        block["solver"] = dict(blocks[0].get("solver", {}), chunks=n,
                               seconds_per_chunk=[b.get("solver", {}).get("seconds") for b in blocks])
        cases.append(dict(case, frf=block))
    joined["cases"] = cases
    joined["comparison"] = frf.comparison([(c["name"], c["frf"]["outputs"]) for c in cases])
    joined["provenance"] = dict(parts[0]["provenance"], wall_seconds=max(p["provenance"]["wall_seconds"] for p in parts),
                                chunks=n)
    return joined

