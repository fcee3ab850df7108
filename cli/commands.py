"""``freefree serve``, ``freefree worker`` and ``freefree submit`` (wired into cli/main.py)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

from cli.report import write_result
from freefree.errors import InputError

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def _settings(data_dir: Optional[str]):
    """The service's settings from the environment; a bad FREEFREE_* value is an InputError naming it."""
    from pydantic import ValidationError

    from jobs.settings import Settings
    if data_dir:
        # the environment carries it to the supervised worker and to anything else this process starts
        os.environ["FREEFREE_DATA_DIR"] = str(Path(data_dir).resolve())
    try:
        return Settings()
    except ValidationError as exc:
        bad = "; ".join(f"FREEFREE_{'_'.join(map(str, e['loc'])).upper()}={e.get('input')!r}: {e['msg']}"
                        for e in exc.errors())
        raise InputError(f"bad setting: {bad}") from None


# -- worker -----------------------------------------------------------------------------------------
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_threads(threads: int) -> None:
    """Let this process and the pool processes it forks use ``threads`` BLAS, MKL and OpenMP threads each: the
    environment for the libraries that load later (a pool process loads scipy's BLAS and MKL with its first
    task, and reads it then), threadpoolctl for those loaded already (numpy's BLAS; a fork keeps the limit).
    Unlimited, every pool process runs as many threads as the host has cores, and two busy ones on a host wait
    on each other's threads (benchmarks/substructure_jobs.py on 2 cores, the shell campaign's first job: 2.1 s on
    one worker and 1.6 s on two with one thread each, 3.7 s and 4.6 s with two)."""
    from threadpoolctl import threadpool_limits
    for var in THREAD_VARIABLES:
        os.environ[var] = str(int(threads))
    threadpool_limits(limits=int(threads))


def worker(data_dir: Optional[str], concurrency: int = 1, pool: str = "prefork", loglevel: str = "info") -> int:
    from worker.celery_app import make_celery
    settings = _settings(data_dir)
    _watch_parent()
    threads = settings.worker_threads
    limit_threads(threads)
    app = make_celery(settings)
    where = "embedded filesystem broker under " + str(settings.data_path) if settings.embedded \
        else "broker " + _redact(settings.broker_url)
    print(f"freefree worker: queue {settings.queue!r}, {where}, data directory {settings.data_path}, "
          f"{threads} BLAS thread{'s' if threads > 1 else ''} per pool process", flush=True)
    app.worker_main(["worker", f"--loglevel={loglevel}", f"--concurrency={concurrency}", f"--pool={pool}",
                     "-Q", settings.queue, "--without-gossip", "--without-mingle", "--without-heartbeat",
                     "-n", f"freefree-{os.getpid()}@%h"])
    return 0


def _watch_parent() -> None:
    """A worker started by ``freefree serve`` ends when serve ends, even if serve was killed."""
    want = os.environ.pop("FREEFREE_SUPERVISOR_PID", "")
    if not want.isdigit():
        return

    def watch():
        while os.getppid() == int(want):
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _redact(url: Optional[str]) -> str:
    if not url or "@" not in url:
        return url or ""
    scheme, _, rest = url.partition("://")
    return f"{scheme}://***@{rest.rpartition('@')[2]}"


# -- serve ------------------------------------------------------------------------------------------
class WorkerSupervisor:
    """Runs one ``freefree worker`` on the embedded broker and restarts it when it dies."""

    def __init__(self, settings, concurrency: int = 1):
        self.settings, self.concurrency = settings, concurrency
        self.proc: Optional[subprocess.Popen] = None
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="worker-supervisor", daemon=True)

    def _spawn(self) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "cli.main", "worker", "--data-dir", str(self.settings.data_path),
               "--concurrency", str(self.concurrency)]
        return subprocess.Popen(cmd, env={**os.environ, "FREEFREE_BROKER_URL": "",
                                          "FREEFREE_SUPERVISOR_PID": str(os.getpid())})

    def start(self):
        self.proc = self._spawn()
        print(f"freefree serve: started worker pid {self.proc.pid} (embedded filesystem broker)", flush=True)
        self.thread.start()

    def _loop(self):
        delay = 1.0
        while not self.stopping.is_set():
            rc = self.proc.wait()
            if self.stopping.is_set():
                return
            print(f"freefree serve: worker pid {self.proc.pid} exited ({rc}); restarting in {delay:.0f} s",
                  file=sys.stderr, flush=True)
            if self.stopping.wait(delay):
                return
            delay = min(delay * 2, 30.0)
            self.proc = self._spawn()
            requeue_running(self.settings)

    def stop(self):
        self.stopping.set()
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def requeue_running(settings) -> None:
    """After the embedded worker died, its running jobs' messages are gone: send them again."""
    from worker.celery_app import job_sender, make_celery
    send = job_sender(make_celery(settings))
    for rec in settings.store().running_jobs():
        send(rec["id"])


def serve(host: str, port: int, data_dir: Optional[str], concurrency: int = 1) -> int:
    import uvicorn

    from service.main import create_app
    settings = _settings(data_dir)
    if not settings.key_table():
        if host not in LOOPBACK:
            print(f"freefree serve: no API keys configured (FREEFREE_API_KEYS); refusing to bind {host}, "
                  "binding to 127.0.0.1 (loopback only)", flush=True)
            host = "127.0.0.1"
        else:
            print("freefree serve: no API keys configured (FREEFREE_API_KEYS): loopback only, every caller "
                  "is principal 'local'", flush=True)
    supervisor = None
    if settings.embedded:
        print(f"freefree serve: no broker configured (FREEFREE_BROKER_URL): embedded filesystem broker under "
              f"{settings.data_path}", flush=True)
        supervisor = WorkerSupervisor(settings, concurrency)
        supervisor.start()
    else:
        print(f"freefree serve: broker {_redact(settings.broker_url)}; start workers with 'freefree worker'",
              flush=True)
    class Server(uvicorn.Server):
        async def shutdown(self, sockets=None):
            await super().shutdown(sockets)
            if supervisor is not None:       # before uvicorn re-raises the signal that stopped it
                await asyncio.to_thread(supervisor.stop)

    try:
        Server(uvicorn.Config(create_app(settings), host=host, port=port, log_level="info")).run()
    finally:
        if supervisor is not None:
            supervisor.stop()
    return 0


# -- migrate-store ----------------------------------------------------------------------------------
def migrate_store(data_dir: str) -> int:
    from jobs.legacy import import_file_store
    if not Path(data_dir).is_dir():
        raise InputError(f"{data_dir}: no such data directory")
    settings = _settings(data_dir)
    report = import_file_store(settings.data_path, settings.store())
    for problem in report.problems:
        print(f"freefree migrate-store: skipped {problem}", file=sys.stderr)
    print(f"freefree migrate-store: imported {report.jobs} jobs, {report.matrices} matrices, {report.keys} "
          f"idempotency keys into {_redact(settings.store().database_url)}" +
          (f"; {report.skipped} files skipped" if report.skipped else ""))
    return 0


# -- submit -----------------------------------------------------------------------------------------
def _bar(fraction: float, stage: str, status: str) -> str:
    n = int(round(30 * max(0.0, min(1.0, fraction))))
    return f"\r[{'#' * n}{' ' * (30 - n)}] {100 * fraction:5.1f}% {status}: {stage[:50]:<50}"


def submit(spec_path: str, server: str, api_key: Optional[str], output: Optional[str],
           poll: float = 0.5, timeout: Optional[float] = None) -> int:
    """Upload the spec's local files (those stored already are not sent again), submit, follow the
    progress, write the result: :class:`freefree_client.Client` does the talking."""
    from pydantic import ValidationError

    from freefree_client import Client, ClientError
    from schemas.spec import parse_spec
    path = Path(spec_path)
    if not path.is_file():
        raise InputError(f"{path}: spec file not found")
    try:
        spec = json.loads(path.read_text())
        refs = parse_spec(spec).references()
    except (ValueError, ValidationError) as exc:
        raise InputError(f"{path}: not a valid job spec ({str(exc).splitlines()[0]})") from None
    api_key = api_key or os.environ.get("FREEFREE_API_KEY") or None
    tty, last = sys.stderr.isatty(), [None]

    def show(job: dict) -> None:
        line = _bar(job["progress"]["fraction"], job["progress"]["stage"], job["status"])
        if tty:
            print(line, end="", file=sys.stderr, flush=True)
        elif line != last[0]:
            print(line.strip(), file=sys.stderr, flush=True)
        last[0] = line

    with Client(server, api_key, log=lambda msg: print(msg, file=sys.stderr)) as c:
        try:
            spec = c.resolve_paths(spec, refs, path.resolve().parent)
            job = c.submit(spec)
            print(f"job {job['id']} {job['status']}", file=sys.stderr)
            job = c.wait(job["id"], timeout=timeout, on_update=show)
            if tty:
                print(file=sys.stderr)
            if job["status"] != "succeeded":
                err = job.get("error") or {}
                print(f"freefree: job {job['id']} {job['status']}: {err.get('code')}: {err.get('message')}",
                      file=sys.stderr)
                return 1
            result = c.result(job["id"])
        except (ClientError, FileNotFoundError, ValueError, TimeoutError) as exc:
            raise InputError(str(exc)) from None
    write_result(result, output)
    return 0
