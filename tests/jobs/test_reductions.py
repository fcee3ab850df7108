"""Parts reduced side by side and kept reductions (jobs/reductions.py, the reductions kind of chunks), in
process on both backends: the chunked run equals the one-task run, a later job of the same owner reuses every
reduction and says so, another owner or another cutoff does not, a file never recorded or not matching its
record is never used, and retention deletes a kept reduction no live job uses."""
from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from freefree_client import _slot
from jobs import retention
from jobs import tables as t
from jobs.clock import ManualClock, now, shift
from jobs.execute import execute, execute_chunk
from jobs.reductions import Reductions
from jobs.stored import store_cb_files
from jobs.store import Store
from schemas.spec import parse_spec

pytestmark = pytest.mark.timeout(300)


def stored_spec(st: Store, owner: str, spec_path: Path, work: Path) -> dict:
    """The CLI spec at ``spec_path`` with its files stored as ``owner``'s matrices (ids)."""
    spec = json.loads(spec_path.read_text())
    done: dict[Path, str] = {}
    for key in parse_spec(spec).references():
        holder, field = _slot(spec, key)
        path = spec_path.parent / holder[field]["path"]
        if path not in done:
            copy_ = work / f"{len(done)}_{path.parent.name}_{path.name}"
            shutil.copyfile(path, copy_)
            done[path] = store_cb_files(st, owner, None, "input", {"m": str(copy_)})["m"]["id"]
        holder[field] = {"id": done[path]}
    return spec


def run(st: Store, owner: str, spec: dict, *, parallel: bool) -> tuple[dict, dict]:
    """Submit and run a job in process: with ``parallel`` its chunk messages (and those a chunk sends for
    the job's next stage) are run one after another as the worker's chunk task would (in the order sent),
    else it runs as one task. (result, record)."""
    jid = st.create_job(owner, spec)["id"]
    sent: list[tuple[int, int, str]] = []

    def send(job_id: str, i: int, n: int, kind: str) -> None:
        sent.append((i, n, kind))
    status = execute(st, jid, max_attempts=3, heartbeat_seconds=5, dispatch_chunk=send if parallel else None)
    while sent:
        i, n, kind = sent.pop(0)
        status = execute_chunk(st, jid, i, n, heartbeat_seconds=5, dispatch_chunk=send, kind=kind)
    rec = st.get_job(jid)
    assert status == "succeeded" and rec["status"] == "succeeded", rec
    return st.get_result(jid), rec


def same(a: dict, b: dict, tol: float = 1e-10) -> None:
    """Two results agree to ``tol`` (relative to each array's largest value), provenance and reuse aside."""
    def walk(x, y, where):
        if isinstance(x, dict):
            keys = set(x) - {"provenance", "reused", "seconds", "transform_seconds"}
            assert keys == set(y) - {"provenance", "reused", "seconds", "transform_seconds"}, where
            for k in keys:
                walk(x[k], y[k], f"{where}.{k}")
        elif isinstance(x, list) and x and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            scale = max(np.abs(xa).max(), np.abs(ya).max(), 1e-300)
            assert xa.shape == ya.shape and np.abs(xa - ya).max() <= tol * scale, where
        elif isinstance(x, list):
            assert len(x) == len(y), where
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{where}[{i}]")
        elif isinstance(x, float) and isinstance(y, float):
            assert abs(x - y) <= tol * max(abs(x), abs(y), 1e-300) or abs(x - y) < 1e-12, (where, x, y)
        else:
            assert x == y, (where, x, y)
    walk(a, b, "result")


def test_parts_reduced_side_by_side_equal_one_task_and_a_later_job_reuses_them(store_factory, launcher, tmp_path):
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    one, _ = run(st, "alice", spec, parallel=False)            # one task: reduces both parts and keeps them
    assert [one["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [False, False]
    kept = Reductions(st)
    with st.db.writing() as conn:                                # forget them: the parallel run reduces again
        conn.execute(t.reductions.delete())
    par, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["kind"] == "reductions" and rec["chunks"]["of"] == 2, rec["chunks"]
    assert [par["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [False, False]
    same(par, one)
    # the same parts again: every reduction reused, in one task (nothing left to reduce side by side)
    again, rec = run(st, "alice", spec, parallel=True)
    assert rec.get("chunks") is None
    assert [again["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [True, True]
    assert again["substructures"]["vehicle"]["key"] == par["substructures"]["vehicle"]["key"]
    same(again, one)
    assert sorted(kept.used_by(rec["id"])) == sorted(par["substructures"][p]["key"] for p in ("vehicle", "payload"))


def _count_reads(monkeypatch) -> list[str]:
    """The labels of every matrix and DOF table the jobs layer reads from here on."""
    import jobs.inputs as inputs
    reads: list[str] = []
    for name in ("read_matrix", "read_dof_table"):
        real = getattr(inputs, name)

        def counted(*a, real=real, **kw):
            reads.append(kw["label"])
            return real(*a, **kw)
        monkeypatch.setattr(inputs, name, counted)
    return reads


def test_a_part_is_read_only_to_reduce_it(store_factory, launcher, tmp_path, monkeypatch):
    """Each input of a part reduced in the job is read once, by the task that reduces it: the task that
    assembles the reductions side by side and a later job that reuses them read none of the parts' matrices,
    and still record every input's provenance (the same sha256 as the job that read them)."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    refs = sorted(k for k in parse_spec(spec).references() if not k.endswith(".drawing"))
    reads = _count_reads(monkeypatch)
    first, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["of"] == 2
    assert sorted(label.split(" ")[0] for label in reads) == refs       # each once, in its chunk
    del reads[:]
    again, rec = run(st, "alice", spec, parallel=False)
    assert [again["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [True, True]
    assert reads == []
    assert again["provenance"]["inputs"] == first["provenance"]["inputs"]
    assert sorted(again["provenance"]["inputs"]) == sorted(parse_spec(spec).references())
    same(again, first)


def test_frequency_response_chunks_take_the_kept_reductions(store_factory, launcher, tmp_path, monkeypatch):
    """A direct frequency response in two chunks: the first job reduces both parts side by side, a second
    job (nothing left to reduce, so split by frf.chunks) has each chunk take both kept reductions, reading
    none of the parts' matrices, and equals the first."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    spec["frf"] = {**spec["frf"], "method": "direct", "chunks": 2, "damping": {"structural": 0.02}}
    first, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["kind"] == "reductions"
    reads = _count_reads(monkeypatch)
    again, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["kind"] == "frf" and rec["chunks"]["of"] == 2, rec["chunks"]
    assert [again["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [True, True]
    assert reads == []
    for result in (first, again):              # how the response was split is its solver record's business
        for case in result["cases"]:
            case["frf"].pop("solver")
    same(again, first)


def test_another_owner_or_another_cutoff_does_not_reuse(store_factory, launcher, tmp_path):
    st = store_factory()
    alice = stored_spec(st, "alice", launcher, tmp_path)
    first, _ = run(st, "alice", alice, parallel=True)
    bob = stored_spec(st, "bob", launcher, tmp_path)           # the same files, bob's uploads
    theirs, _ = run(st, "bob", bob, parallel=True)
    assert [theirs["substructures"][p]["reused"] for p in ("vehicle", "payload")] == [False, False]
    assert theirs["substructures"]["payload"]["key"] == first["substructures"]["payload"]["key"]
    assert Reductions(st).kept("bob", first["substructures"]["payload"]["key"]) is not None
    other = copy.deepcopy(alice)
    other["substructures"][1]["reduce"]["cutoff_hz"] = 200.0
    changed, _ = run(st, "alice", other, parallel=True)
    assert changed["substructures"]["vehicle"]["reused"] is True
    assert changed["substructures"]["payload"]["reused"] is False
    assert changed["substructures"]["payload"]["key"] != first["substructures"]["payload"]["key"]


def test_a_reduction_file_never_recorded_or_not_matching_its_record_is_not_used(store_factory, launcher, tmp_path):
    """A crash after the file was renamed into place but before its record: nobody finds it. A recorded
    file whose bytes changed (a torn write on a disk that lied): it is not read; the part is reduced again."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    first, rec = run(st, "alice", spec, parallel=False)
    kept = Reductions(st)
    key = first["substructures"]["payload"]["key"]
    assert kept.take("alice", key, rec["id"]) is not None
    row = kept.kept("alice", key)
    (kept.root / row.file).write_bytes(b"not a reduction")
    assert kept.take("alice", key, rec["id"]) is None
    again, _ = run(st, "alice", spec, parallel=False)
    assert again["substructures"]["payload"]["reused"] is False
    assert again["substructures"]["vehicle"]["reused"] is True
    same(again, first)
    with st.db.writing() as conn:                                # the file stays, its record is gone
        conn.execute(t.reductions.delete().where(t.reductions.c.key == key))
    assert kept.kept("alice", key) is None and kept.take("alice", key, rec["id"]) is None
    assert not list(kept.root.rglob("*.tmp"))                   # no temporary file left behind


def test_retention_deletes_a_kept_reduction_no_live_job_uses(store_factory, launcher, tmp_path):
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    clock = ManualClock()
    _, old = run(st, "alice", spec, parallel=False)
    kept = Reductions(st)
    keys = kept.used_by(old["id"])
    files = [kept.root / kept.kept("alice", k).file for k in keys]
    assert len(keys) == 2 and all(f.is_file() for f in files)
    with st.db.writing() as conn:                                # made and last used 40 days ago
        conn.execute(t.reductions.update().values(used_at=shift(now(), -40 * 86400.0)))
        conn.execute(t.jobs.update().where(t.jobs.c.id == old["id"]).values(finished_at=shift(now(), -40 * 86400.0)))
    live = st.create_job("alice", spec)["id"]                    # a queued job that uses the vehicle's
    with st.db.writing() as conn:
        conn.execute(t.job_reductions.insert().values(job_id=live, key=keys[0], owner="alice"))
    done = retention.sweep(st, 30.0, clock=clock)
    assert old["id"] in done.expired                             # it no longer holds its reductions
    assert done.reductions == [files[1].relative_to(kept.root).as_posix()]
    assert kept.kept("alice", keys[0]) is not None and files[0].is_file()
    assert kept.kept("alice", keys[1]) is None and not files[1].is_file()
