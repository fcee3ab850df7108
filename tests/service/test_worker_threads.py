"""A worker's BLAS, MKL and OpenMP threads: ``FREEFREE_WORKER_THREADS`` (1 unless given), and a pool process
(forked after the limit, as Celery's prefork pool does) runs every numerics library it loads on that many
threads, those loaded before the fork (numpy's BLAS) and after it (scipy's BLAS, MKL for PARDISO, OpenMP)
alike."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jobs.settings import Settings

REPO = Path(__file__).resolve().parents[2]
CHILD = """
import json, multiprocessing as mp, sys
import numpy                                   # loaded before the limit, as the worker's main process has it
from cli.commands import limit_threads
limit_threads(int(sys.argv[1]))

def report(q):
    import numpy as np, scipy.linalg, scipy.sparse as sp
    from threadpoolctl import threadpool_info
    from freefree.factor import factorize
    factorize(sp.identity(50, format="csc"), symmetric=True)     # loads the sparse backend (PARDISO's MKL)
    scipy.linalg.eigh(np.eye(4))
    q.put([(i["internal_api"], i["num_threads"]) for i in threadpool_info()])

ctx = mp.get_context("fork")
q = ctx.Queue()
p = ctx.Process(target=report, args=(q,))
p.start()
print(json.dumps(q.get(timeout=120)))
p.join()
"""


def test_one_thread_per_pool_process_unless_given(monkeypatch):
    monkeypatch.delenv("FREEFREE_WORKER_THREADS", raising=False)
    assert Settings().worker_threads == 1
    monkeypatch.setenv("FREEFREE_WORKER_THREADS", "4")
    assert Settings().worker_threads == 4


@pytest.mark.parametrize("threads", [1, 2])
def test_a_forked_pool_process_runs_every_library_on_the_workers_threads(threads):
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", CHILD, str(threads)], cwd=REPO, env={**env, "PYTHONPATH": str(REPO)},
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    libs = json.loads(out.stdout.strip().splitlines()[-1])
    assert {"blas", "openmp"} <= {api if api == "openmp" else "blas" for api, _ in libs}, libs
    assert [n for _, n in libs] == [threads] * len(libs), libs
