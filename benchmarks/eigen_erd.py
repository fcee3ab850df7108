"""Benchmark: ERD + pendulum control + lowest modes of 3D solid models, against plain scipy eigsh.

Model: a free-free hexahedral block (benchmarks/models.py) with a dead-load geometric stiffness (axial
compression), so the uncontrolled model has pendulum modes. Each row runs in its own subprocess so that
its peak memory (ru_maxrss) is its own.

    python benchmarks/eigen_erd.py                  # 20k, 100k, 300k DOF, 30 modes
    python benchmarks/eigen_erd.py --sizes 20000 --modes 30
    python benchmarks/eigen_erd.py --sizes 100000 --repeat 3 --crossover    # median of 3, rows in turn

Rows:
- freefree (auto): prepare + control + 30 modes through freefree.analysis, the job code path
  (PARDISO when pypardiso is installed, bordered Schur shift-invert, ARPACK on the shared factor);
- freefree (block): the same ERD, control, bordered operator and factorization, with the block
  Krylov-Schur solver (a pass over the factor per block of vectors) instead of ARPACK's one per vector,
  which freefree (auto) uses for symmetric cases;
- freefree (superlu): the same with the fallback factorization (SuperLU);
- scipy eigsh default: eigsh(K + KG, M, sigma) of the untransformed model, scipy's own SuperLU shift-invert
  (the baseline; only where it finishes in minutes);
- eigsh + PARDISO: the untransformed model with a PARDISO factorization behind OPinv (best available
  factorization, no ERD, no control), with the threads a user gets (the baseline of the ratio column);
- eigsh + PARDISO, OpenBLAS on one thread: the same in the thread setup freefree's Krylov loop runs in
  (MKL on its threads, OpenBLAS on one).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def build(n_dof: int):
    from benchmarks.models import hex_block_for_dofs
    return hex_block_for_dofs(n_dof)


def erd_inputs(solid):
    from freefree.analysis import ErdSettings, Model
    from freefree.dofsets import DofTable
    dofs = DofTable(solid.grid, solid.component, solid.xyz)
    lx, ly = solid.xyz[:, 0].max(), solid.xyz[:, 1].max()
    model = Model(dofs, solid.M, solid.K, {"dead": solid.KG})
    return model, ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), solid.cset)


def run_freefree(n_dof: int, modes: int, backend: str, algorithm: str = "auto") -> dict:
    import psutil
    from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
    solid = build(n_dof)
    model, erd = erd_inputs(solid)
    t0 = time.perf_counter()
    em = prepare(model, erd)
    rss_before = psutil.Process().memory_info().rss / 2**20
    r = analyse_case(em, CaseSpec("dead-controlled", ["dead"], True),
                     EigenSettings(n_modes=modes, method="lanczos", backend=backend, algorithm=algorithm))
    seconds = time.perf_counter() - t0
    f = [m["frequency_hz"] for m in r["modes"]]
    sv = r["solver"]
    return {"seconds": seconds, "n": solid.K.shape[0], "f": f, "backend": sv["backend"],
            "factor_s": sv["factor_seconds"], "krylov_s": sv["solve_seconds"] + sv["orthogonalization_seconds"],
            "factor_mb": sv["factor_nnz"] * 8 / 1e6, "max_rigid_hz": r["max_rigid_frequency_hz"],
            "solves": r["solver"]["operator_solves"], "passes": r["solver"]["block_passes"],
            "solve_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - rss_before}


class CountedSolve:
    """A factor's solve that counts its calls (the baseline's passes over the factor)."""

    def __init__(self, factor):
        self.factor, self.calls = factor, 0

    def __call__(self, b: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.factor.solve(b)


def run_plain(n_dof: int, modes: int, factor: str, sigma: float) -> dict:
    import scipy.sparse.linalg as spla
    from threadpoolctl import threadpool_limits
    from freefree.factor import factorize
    from freefree.threads import sequential_openblas
    solid = build(n_dof)
    K = (solid.K + solid.KG).tocsc()
    M = solid.M.tocsc()
    t0 = time.perf_counter()
    # scipy's default on one thread (SuperLU is sequential; OpenBLAS's threads only slow ARPACK's small
    # products); eigsh + PARDISO with the threads a user gets, or with OpenBLAS on one thread and MKL on
    # its own (the thread setup freefree's ARPACK runs in: the strongest form of the baseline)
    # factories, called for this row's setup only: a threadpool_limits applies its limit when it is made
    limits = {"default": lambda: threadpool_limits(1), "pardiso": contextlib.nullcontext,
              "pardiso-openblas1": sequential_openblas}[factor]
    phases = {}
    with limits():
        if factor == "default":
            w, _ = spla.eigsh(K, k=modes, M=M, sigma=sigma, which="LM")
            fmb = None
        else:
            f = factorize((K - sigma * M).tocsr(), symmetric=True, backend="pardiso")
            t1 = time.perf_counter()
            solve = CountedSolve(f)
            op = spla.LinearOperator(K.shape, matvec=solve, dtype=float)
            w, _ = spla.eigsh(K, k=modes, M=M, sigma=sigma, OPinv=op, which="LM")
            fmb = f.factor_nnz * 8 / 1e6
            phases = {"factor_s": t1 - t0, "krylov_s": time.perf_counter() - t1}
    seconds = time.perf_counter() - t0
    w = np.sort(w)
    return {"seconds": seconds, "n": K.shape[0], "f": (np.sqrt(np.abs(w)) / 2 / np.pi).tolist(),
            "factor_mb": fmb, "passes": solve.calls if factor != "default" else None, **phases}


def plain_shift(n_dof: int) -> dict:
    """The baselines' shift, -(2 pi)^2 + 1.25 x the Rayleigh-Ritz pendulum estimate freefree uses (so that
    every row solves with the same shift), computed in a process of its own: run in the baseline's process
    (an ERD transformation and a factorization of K_mm before the baseline's own), it left that factorization
    and its solves about 1.5x slower (profiled at 100k), which handicapped the baseline."""
    return {"sigma": -(2 * np.pi) ** 2 + 1.25 * _pendulum_estimate(build(n_dof))}


def _pendulum_estimate(solid) -> float:
    """The same Rayleigh-Ritz estimate freefree uses, so both rows solve with the same shift."""
    from freefree.analysis import prepare
    from freefree.control import phi_mr
    from freefree.eigen import rigid_subspace_eigenvalues
    model, erd = erd_inputs(solid)
    em = prepare(model, erd)
    K = em.stiffness(["dead"])[0]
    return min(float(rigid_subspace_eigenvalues(K, em.M, phi_mr(K)).min()), 0.0)


def run_dense_crossover(n_dof: int, modes: int, method: str) -> dict:
    from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
    solid = build(n_dof)
    model, erd = erd_inputs(solid)
    em = prepare(model, erd)
    t0 = time.perf_counter()
    analyse_case(em, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=modes, method=method))
    return {"seconds": time.perf_counter() - t0, "n": solid.K.shape[0]}


def one(kind: str, n_dof: int, modes: int, sigma: float | None = None) -> dict:
    if kind == "freefree-auto":
        out = run_freefree(n_dof, modes, "auto")
    elif kind == "freefree-block":
        out = run_freefree(n_dof, modes, "auto", "block")
    elif kind == "freefree-superlu":
        out = run_freefree(n_dof, modes, "superlu")
    elif kind == "eigsh-default":
        out = run_plain(n_dof, modes, "default", sigma)
    elif kind == "eigsh-pardiso":
        out = run_plain(n_dof, modes, "pardiso", sigma)
    elif kind == "eigsh-pardiso-openblas1":
        out = run_plain(n_dof, modes, "pardiso-openblas1", sigma)
    elif kind == "shift":
        return plain_shift(n_dof)
    elif kind in ("dense", "lanczos"):
        out = run_dense_crossover(n_dof, modes, kind)
    else:
        raise SystemExit(f"unknown kind {kind}")
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def spawn(kind: str, n_dof: int, modes: int, timeout: float, sigma: float | None = None) -> dict | None:
    cmd = [sys.executable, __file__, "--one", kind, str(n_dof), str(modes)] + \
        ([] if sigma is None else ["--sigma", repr(sigma)])
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"timeout": timeout}
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def median_run(runs: list) -> dict | None:
    """The run of median time (the lower middle of an even count), or the first failure."""
    done = sorted((r for r in runs if r is not None and "seconds" in r), key=lambda r: r["seconds"])
    if len(done) < len(runs):
        return next(r for r in runs if r is None or "seconds" not in r)
    return done[(len(done) - 1) // 2]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[20_000, 100_000, 300_000])
    ap.add_argument("--modes", type=int, default=30)
    ap.add_argument("--default-max", type=int, default=30_000,
                    help="run scipy's default eigsh only up to this many DOF (760 s at 100k)")
    ap.add_argument("--superlu-max", type=int, default=30_000)
    ap.add_argument("--crossover", type=int, nargs="*", default=[600, 1200, 2400, 4800])
    ap.add_argument("--timeout", type=float, default=1200)
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of each row, in turn (each its own process); the table gives the median run")
    ap.add_argument("--one", nargs=3, metavar=("KIND", "NDOF", "MODES"))
    ap.add_argument("--sigma", type=float, help="(with --one) the baselines' shift")
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one[0], int(a.one[1]), int(a.one[2]), a.sigma)))
        return
    print(f"# ERD + control + {a.modes} modes, 3D hex block with dead-load K^g; "
          f"{os.cpu_count()} CPUs; seconds, peak RSS MB of the row's process")
    print("| DOF | method | seconds | x faster than scipy default | x faster than eigsh + PARDISO | "
          "factorization s | Krylov phase s (x faster than eigsh + PARDISO's) | "
          "passes over the factor | peak RSS MB | solve's memory MB | factor MB | mode 7 Hz | max rigid Hz |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in a.sizes:
        kinds = ["freefree-auto", "freefree-block", "eigsh-pardiso", "eigsh-pardiso-openblas1"]
        if n <= a.superlu_max:
            kinds.append("freefree-superlu")
        if n <= a.default_max:
            kinds.append("eigsh-default")
        shift = spawn("shift", n, a.modes, a.timeout)
        if shift is None or "sigma" not in shift:
            raise SystemExit(f"the baselines' shift at {n} DOF: {shift}")
        runs: dict[str, list] = {k: [] for k in kinds}
        for _ in range(max(1, a.repeat)):       # in turn, so that a slow spell of the machine hits every row
            for k in kinds:
                runs[k].append(spawn(k, n, a.modes, a.timeout, shift["sigma"]))
        rows = {k: median_run(v) for k, v in runs.items()}
        base = rows.get("eigsh-default")
        plain = rows.get("eigsh-pardiso")
        for k, r in rows.items():
            if r is None or "seconds" not in r:
                print(f"| {n} | {k} | {r} | | | | | | | | | | |")
                continue
            speed = f"{base['seconds'] / r['seconds']:.1f}" if base and "seconds" in base else ""
            vs_plain = f"{plain['seconds'] / r['seconds']:.2f}" if plain and "seconds" in plain else ""
            f_el = r["f"][6]    # the first elastic mode both with and without control (6 rigid/pendulum)
            fmb = "" if r.get("factor_mb") is None else f"{r['factor_mb']:.0f}"
            rig = f"{r['max_rigid_hz']:.1e}" if r.get("max_rigid_hz") is not None else ""
            label = k + (f" ({r['backend']})" if "backend" in r else "")
            solve_mb = f"{r['solve_mb']:.0f}" if "solve_mb" in r else ""
            fac = f"{r['factor_s']:.2f}" if "factor_s" in r else ""
            kry = f"{r['krylov_s']:.2f}" if "krylov_s" in r else ""
            if kry and plain and "krylov_s" in plain:
                kry += f" ({plain['krylov_s'] / r['krylov_s']:.2f})"
            print(f"| {r['n']} | {label} | {r['seconds']:.2f} | {speed} | {vs_plain} | {fac} | {kry} | "
                  f"{r.get('passes') or ''} | "
                  f"{r['peak_rss_mb']:.0f} | {solve_mb} | {fmb} | {f_el:.4f} | {rig} |", flush=True)
    if a.crossover:
        print()
        print("# dense LAPACK vs Lanczos on the ERD system (control + modes, seconds)")
        print("| DOF | dense | lanczos |")
        print("|---|---|---|")
        for n in a.crossover:
            d = spawn("dense", n, min(a.modes, 20), a.timeout)
            l = spawn("lanczos", n, min(a.modes, 20), a.timeout)
            print(f"| {d.get('n', n)} | {d.get('seconds', float('nan')):.2f} | {l.get('seconds', float('nan')):.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
