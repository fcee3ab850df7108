"""A job's heartbeat, beaten by a small process of its own.

While a job runs, its record's ``heartbeat_at`` is renewed every ``heartbeat_seconds``. The sweeper (and a
GET of the job) requeues a running job whose heartbeat is older than ``stale_after_seconds``: its worker was
killed, ran out of memory or lost its host.

The beat runs in a child process, not in a thread of the worker. A LAPACK call made through scipy.linalg (the
dense eigen solves, ``scipy.linalg.eig`` of a nonsymmetric case) holds the GIL for as long as it runs, which
is minutes on a large model. A thread would stop beating for that long, and the sweeper would requeue a job
that is running well: it would then run twice and, at the attempt limit, fail. The child beats until its
standard input closes. The worker closes it when the job ends, and the kernel closes it when the worker dies,
so a lost worker's job still goes stale one beat later. A worker that hangs (rather than dies) keeps its job
alive until the task's hard time limit kills it.

It beats through the plain database driver (:mod:`jobs.beat`), so that it starts in a fraction of a second.
Run by :class:`jobs.execute.Heartbeat` in an isolated interpreter (``python -I``: no current directory or
PYTHONPATH on sys.path, so nothing in the worker's folder can shadow a module), which reports "ready" on its
standard output before the first beat (the job's work does not wait for it: a thread of the worker does, and
beats itself if the child never says it); a store write that fails (a full disk, the database away) is logged
and tried again at the next beat. The database URL comes in ``FREEFREE_DATABASE_URL``, not on the command line.
"""
from __future__ import annotations

import os
import select
import sys
from typing import IO, Callable, Optional

from jobs.beat import Beater

READY = "ready"


def beat_once(store, job_id: str) -> Optional[str]:
    """Renew the job's ``heartbeat_at`` if it is running (a :class:`jobs.store.Store`, the thread fallback);
    return its status (None for an unknown id)."""
    return store.beat(job_id)


def beat_until_closed(beat: Callable[[str], Optional[str]], job_id: str, seconds: float, stdin: IO) -> int:
    """Renew the running job's heartbeat every ``seconds`` until ``stdin`` is closed (or readable) or the job
    is no longer running; return the number of beats."""
    beats = 0
    while True:
        ready, _, _ = select.select([stdin], [], [], seconds)
        if ready:
            return beats
        try:
            status = beat(job_id)
        except Exception as exc:  # noqa: BLE001 - a full disk, the database away: the next beat tries again
            print(f"heartbeat of {job_id}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            continue
        if status != "running":
            return beats
        beats += 1


def main(argv: list[str]) -> int:
    data_dir, job_id, seconds = argv            # the store's URL comes in FREEFREE_DATABASE_URL
    beater = Beater(os.environ["FREEFREE_DATABASE_URL"])
    print(READY, flush=True)
    try:
        beat_until_closed(beater.beat, job_id, float(seconds), sys.stdin)
    finally:
        beater.close()
    return 0


# ``python -I -c LAUNCH PACKAGE_ROOT DATA_DIR JOB_ID SECONDS``
LAUNCH = ("import sys; sys.path.insert(0, sys.argv[1]); from jobs.heartbeat import main; "
          "raise SystemExit(main(sys.argv[2:]))")


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
