"""``freefree migrate-store`` imports a data directory written by the file store of the release before the
SQL records (its ``worker/store.py`` at commit 09efb3d, read from git), idempotently, on both backends."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jobs.store import Store

REPO = Path(__file__).resolve().parents[2]
RELEASE = "09efb3d"


@pytest.fixture
def file_store_module(tmp_path):
    """The file store of the release, loaded from git (it needs only the standard library)."""
    p = subprocess.run(["git", "-C", str(REPO), "show", f"{RELEASE}:worker/store.py"], capture_output=True, text=True)
    if p.returncode:
        pytest.skip(f"the release's file store is not in this checkout's history ({p.stderr.strip()})")
    path = tmp_path / "file_store.py"
    path.write_text(p.stdout)
    spec = importlib.util.spec_from_file_location("file_store_release", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _old_data_dir(fs, root: Path) -> dict[str, str]:
    """A data directory as the release wrote it: a matrix, a queued job bound to an Idempotency-Key, a
    succeeded one with its result, a running one split into chunks, a failed one."""
    old = fs.Store(root)
    np.save(root / "M.npy", np.eye(2))
    meta = old.add_matrix("alice", {"name": "M", "stored_format": "npy", "format": "npy", "kind": "matrix",
                                    "shape": [2, 2], "sha256": "ab" * 32}, root / "M.npy", move=True)
    queued = fs.new_id("job")
    assert old.claim_idempotency("alice", "key-1", queued, "cd" * 32) is None
    old.create_job_once("alice", {"name": "queued"}, queued)
    done = old.create_job("alice", {"name": "done"})["id"]
    old.update_job(done, lambda r: r.update(status="succeeded", attempts=1, started_at=fs.now(), finished_at=fs.now()))
    old.put_result(done, {"cases": [{"name": "a"}]})
    running = old.create_job("bob", {"name": "running"})["id"]
    old.update_job(running, lambda r: r.update(status="running", attempts=1, started_at=fs.now(),
                                               heartbeat_at=fs.now(),
                                               chunks={"of": 3, "done": [0], "started": [0, 1],
                                                       "dispatched_at": fs.now()}))
    failed = old.create_job("alice", {"name": "failed"})["id"]
    old.update_job(failed, lambda r: r.update(status="failed", attempts=3, error={"code": "attempts_exceeded",
                                                                                 "message": "lost"}))
    (root / "jobs" / "job_garbage.json").write_text("{not json")
    return {"matrix": meta["id"], "queued": queued, "done": done, "running": running, "failed": failed}


def _migrate(root: Path, database_url) -> str:
    from tests.service.conftest import base_env
    env = base_env(**({"FREEFREE_DATABASE_URL": database_url} if database_url else {}))
    p = subprocess.run([sys.executable, "-m", "cli.main", "migrate-store", "--data-dir", str(root)], env=env,
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout + p.stderr


def test_migrate_store_imports_a_release_data_directory_once(file_store_module, tmp_path, database_url):
    root = tmp_path / "data"
    ids = _old_data_dir(file_store_module, root)
    out = _migrate(root, database_url)
    assert "imported 4 jobs, 1 matrices, 1 idempotency keys" in out and "job_garbage.json" in out, out
    assert "imported 0 jobs, 0 matrices, 0 idempotency keys" in _migrate(root, database_url)   # idempotent
    st = Store(root, database_url)
    assert st.list_jobs("alice")[1] == 3 and st.list_jobs("bob")[1] == 1
    assert st.active_jobs("alice") == 1 and st.active_jobs("bob") == 1
    q = st.get_job(ids["queued"])
    assert q["status"] == "queued" and q["outbox"] == "pending"         # its message may be lost: resent
    assert st.outbox_due(pending_after=0, resend_after=600) == [ids["queued"]]
    assert st.idempotent_job("alice", "key-1") == {"job_id": ids["queued"], "spec_sha256": "cd" * 32}
    assert st.get_result(ids["done"]) == {"cases": [{"name": "a"}]}
    assert st.get_job(ids["done"])["status"] == "succeeded"
    r = st.get_job(ids["running"])
    assert r["chunks"]["done"] == [0] and r["chunks"]["started"] == [0, 1] and r["attempts"] == 1
    f = st.get_job(ids["failed"])
    assert f["attempts"] == 3 and f["error"]["code"] == "attempts_exceeded"
    meta = st.get_matrix(ids["matrix"])
    assert meta["owner"] == "alice" and np.array_equal(np.load(st.matrix_path(meta)), np.eye(2))
    assert st.stored_bytes("alice") == meta["bytes"] > 0
