"""Import a data directory written by the file store (before the records moved into SQL).

The file store kept ``jobs/job_<id>.json``, ``matrices/<id>/meta.json`` beside the matrix,
``results/<id>.json`` and ``idempotency/<sha256(owner NUL key)>``. The matrix and result files are where the
SQL store expects them; the records are inserted, skipping any recorded already, so a second run (or a run
interrupted half-way) imports only what is missing. A queued job's message may have been lost with the old
deployment: it is imported with its message pending, and the sweeper sends it (a second message never runs a
job twice). The old files are left in place.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

from jobs.status import JobStatus, Outbox
from jobs.store import ID_RE, Store, parse_time

BATCH = 2000
_HASH_RE = re.compile(r"^[0-9a-f]{64}$")
_TIMES = ("created_at", "started_at", "finished_at", "heartbeat_at")


@dataclass(frozen=True)
class ImportReport:
    jobs: int              # job records inserted by this run
    matrices: int
    keys: int              # idempotency bindings
    skipped: int           # unreadable or malformed files (named in ``problems``)
    problems: tuple[str, ...]


def _read(path: Path) -> Optional[dict]:
    try:
        obj = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def _time(value: Optional[str]) -> Optional[str]:
    """The file store's ISO times (microseconds left out when zero) in the fixed-width form."""
    t = parse_time(value)
    return t.isoformat(timespec="microseconds") if t is not None else None


def legacy_record(old: dict) -> dict:
    """A job record of the file store as the SQL store's record."""
    status = old["status"] if old.get("status") in {s.value for s in JobStatus} else JobStatus.FAILED.value
    rec = {"id": old["id"], "owner": str(old["owner"]), "status": status, "name": old.get("name"),
           "spec": old.get("spec") or {}, "progress": old.get("progress") or {"stage": status, "fraction": 0.0},
           "error": old.get("error"), "attempts": int(old.get("attempts") or 0), "runner": None,
           "outbox": Outbox.PENDING.value if status == JobStatus.QUEUED.value else None, "sent_at": None,
           "joining": bool(old.get("joining")), **{k: _time(old.get(k)) for k in _TIMES}}
    chunks = old.get("chunks")
    if isinstance(chunks, dict) and "of" in chunks:
        rec["chunks"] = {"of": int(chunks["of"]), "done": [int(i) for i in chunks.get("done", [])],
                         "started": [int(i) for i in chunks.get("started", [])],
                         "dispatched_at": _time(chunks.get("dispatched_at"))}
    return rec


def _old_jobs(root: Path, problems: list[str]) -> Iterator[dict]:
    for p in sorted((root / "jobs").glob("job_*.json")):
        old = _read(p)
        if old is None or not ID_RE.match(str(old.get("id", ""))) or "owner" not in old:
            problems.append(f"{p}: not a job record")
            continue
        yield legacy_record(old)


def import_file_store(data_dir: str | Path, store: Store) -> ImportReport:
    """Import the file store's records under ``data_dir`` into ``store`` (idempotent)."""
    root, problems = Path(data_dir).resolve(), []
    n_matrices = 0
    for meta_path in sorted((root / "matrices").glob("mat_*/meta.json")):
        meta = _read(meta_path)
        if meta is None or meta.get("id") != meta_path.parent.name or "owner" not in meta:
            problems.append(f"{meta_path}: not a matrix's metadata")
            continue
        n_matrices += store.insert_matrix({**meta, "created_at": _time(meta.get("created_at"))})
    n_jobs, owners, batch = 0, {}, []
    for rec in _old_jobs(root, problems):
        owners[rec["id"]] = rec["owner"]
        batch.append(rec)
        if len(batch) == BATCH:
            n_jobs += store.import_jobs(batch)
            batch = []
    n_jobs += store.import_jobs(batch)
    n_keys = 0
    for p in sorted((root / "idempotency").glob("*")):
        binding = _read(p) if _HASH_RE.match(p.name) else None
        if binding is None or "job_id" not in binding:
            problems.append(f"{p}: not an idempotency binding")
            continue
        owner = owners.get(binding["job_id"])
        if owner is None:            # its first request died before the record: nothing to return
            continue
        n_keys += store.import_idempotency(owner, p.name, binding["job_id"], str(binding.get("spec_sha256", "")))
    return ImportReport(n_jobs, n_matrices, n_keys, len(problems), tuple(problems))
