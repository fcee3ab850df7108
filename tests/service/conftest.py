"""Fixtures for the service tests: a real Redis, real ``freefree worker`` / ``freefree serve`` processes."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
# the Redis the service tests use: FREEFREE_TEST_REDIS_URL, else database FREEFREE_TEST_REDIS_DB (5) on
# 127.0.0.1:6379. The tests mark the database as theirs and flush only a database that was empty or theirs.
_URL = urlsplit(os.environ.get("FREEFREE_TEST_REDIS_URL")
                or f"redis://127.0.0.1:6379/{os.environ.get('FREEFREE_TEST_REDIS_DB', '5')}")
REDIS_HOST, REDIS_PORT = _URL.hostname or "127.0.0.1", _URL.port or 6379
REDIS_DB = int((_URL.path or "/0").lstrip("/") or 0)
MARKER = "freefree:tests-own-this-database"
TERMINAL = ("succeeded", "failed", "cancelled")


def redis_url() -> str:
    return f"redis://{REDIS_HOST}:{REDIS_PORT}/{REDIS_DB}"


def _redis_up() -> bool:
    try:
        with socket.create_connection((REDIS_HOST, REDIS_PORT), timeout=1) as s:
            s.sendall(b"PING\r\n")
            return s.recv(16).startswith(b"+PONG")
    except OSError:
        return False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def base_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FREEFREE_")}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.update({k: str(v) for k, v in extra.items()})
    return env


def start(cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
    f = open(log, "wb")
    try:
        return subprocess.Popen(cmd, env=env, cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        f.close()


def stop(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGTERM the process group we started, then SIGKILL it."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)       # also any child left in the group
    except ProcessLookupError:
        pass
    proc.wait(5)


def wait_job(client, job_id: str, timeout: float = 60.0, headers=None) -> dict:
    t0 = time.monotonic()
    while True:
        r = client.get(f"/v1/jobs/{job_id}", headers=headers or {})
        assert r.status_code == 200, r.text
        job = r.json()
        if job["status"] in TERMINAL:
            return job
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s: {job}")
        time.sleep(0.1)


@pytest.fixture(scope="session")
def redis_env():
    if not _redis_up():
        pytest.skip(f"no Redis on {REDIS_HOST}:{REDIS_PORT}")
    import redis
    r = redis.Redis(host=REDIS_HOST, port=REDIS_PORT, db=REDIS_DB)
    if r.dbsize() and not r.exists(MARKER):
        pytest.exit(f"Redis database {REDIS_DB} on {REDIS_HOST}:{REDIS_PORT} holds {r.dbsize()} keys the tests did "
                    "not write; point FREEFREE_TEST_REDIS_URL at an empty database (the tests flush it)", 3)
    r.flushdb()
    r.set(MARKER, "1")
    yield {"broker_url": redis_url(), "queue": f"freefree-test-{uuid.uuid4().hex[:10]}"}
    r.flushdb()


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def redis_worker(redis_env, data_dir, tmp_path_factory):
    """A real ``freefree worker`` process on the test queue of the test Redis db."""
    log = tmp_path_factory.mktemp("logs") / "worker.log"
    env = base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=redis_env["queue"])
    proc = start([sys.executable, "-m", "cli.main", "worker", "--data-dir", str(data_dir), "--concurrency", "1"],
                 env, log)
    yield proc
    stop(proc)
    if proc.returncode not in (0, -signal.SIGTERM, -signal.SIGKILL):
        print(log.read_text()[-4000:])


@pytest.fixture(scope="module")
def make_client(redis_env, data_dir):
    """In-process API (TestClient) sharing the data dir and queue with the worker process."""
    from fastapi.testclient import TestClient

    from service.main import create_app
    from jobs.settings import Settings
    clients = []

    def make(**overrides):
        kw = {"broker_url": redis_env["broker_url"], "queue": redis_env["queue"], "data_dir": data_dir,
              **overrides}
        if kw["queue"] == "idle":                  # a queue no worker consumes: jobs stay queued
            kw["queue"] = redis_env["queue"] + "-idle"
        s = Settings(_env_file=None, **kw)
        c = TestClient(create_app(s))
        clients.append(c)
        return c
    yield make
    for c in clients:
        c.close()


@pytest.fixture
def beam_spec(tmp_path):
    from cli.validate import write_beam_example
    return write_beam_example(tmp_path / "example")


@pytest.fixture(scope="module")
def serve_embedded(tmp_path_factory):
    """``freefree serve`` with no broker configured (embedded filesystem broker, supervised worker)."""
    root = tmp_path_factory.mktemp("embedded")
    port = free_port()
    env = base_env(FREEFREE_BROKER_URL="")
    proc = start([sys.executable, "-m", "cli.main", "serve", "--port", str(port), "--data-dir", str(root / "data")],
                 env, root / "serve.log")
    url = f"http://127.0.0.1:{port}"
    wait_ready(url, proc, root / "serve.log")
    yield {"url": url, "proc": proc, "root": root}
    stop(proc, grace=15)


def wait_ready(url: str, proc, log: Path, timeout: float = 30.0) -> None:
    """Poll /readyz until the server answers 200; stop it and fail with its log if it exits or times out."""
    t0 = time.monotonic()
    while True:
        if proc.poll() is not None:
            raise AssertionError("freefree serve exited:\n" + log.read_text()[-4000:])
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() - t0 > timeout:
            stop(proc)
            raise AssertionError(f"freefree serve not ready after {timeout:.0f} s")
        time.sleep(0.1)
