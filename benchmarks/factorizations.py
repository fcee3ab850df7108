"""Benchmark: the factorization behind the eigen solve, on three model families, against scipy's default.

For each family (benchmarks/families.py: a hex solid, a truss lattice with face diagonals, a cylinder of
shell quads; free-free, two pendulum modes) at about ``--dofs`` DOF, one uncontrolled dead-load case,
``--modes`` modes:

- the baseline: scipy's default ``eigsh(K + K^g, M, sigma)`` on the untransformed model (SuperLU with
  COLAMD behind ARPACK), with the same shift;
- freefree as installed (``backend="auto"``, the job code path: ERD, bordered Schur solve, ARPACK
  on the shared factorization);
- freefree with each factorization installed here behind the same solver (benchmarks/factor_candidates.py).

Seconds are the fastest of ``--repeat`` runs (default one) of each row, all in this process, in turn; the
table gives each row's ratio to the baseline and to the best factorization measured.

    python benchmarks/factorizations.py [--dofs 20000] [--modes 30] [--families hex truss shell] [--repeat 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.factor_candidates import candidates  # noqa: E402
from benchmarks.families import FAMILIES, family_for_dofs  # noqa: E402


def scipy_default(case, modes: int, sigma: float) -> tuple[float, np.ndarray]:
    import scipy.sparse.linalg as spla
    from threadpoolctl import threadpool_limits
    K = (case.model.stiffness + case.model.geometric_stiffness["dead"]).tocsc()
    M = case.model.mass.tocsc()
    t0 = time.perf_counter()
    with threadpool_limits(1):
        w = spla.eigsh(K, k=modes, M=M, sigma=sigma, which="LM", return_eigenvectors=False)
    return time.perf_counter() - t0, np.sort(w)


def freefree(em, modes: int, backend) -> tuple[float, np.ndarray, dict]:
    from freefree.analysis import CaseSpec, EigenSettings, analyse_case
    em.fill_ordering = None         # each row computes its own ordering (the model keeps the last one)
    t0 = time.perf_counter()
    r = analyse_case(em, CaseSpec("dead", ["dead"], False), EigenSettings(n_modes=modes, method="lanczos",
                                                                          backend=backend))
    return time.perf_counter() - t0, np.array([m["eigenvalue"] for m in r["modes"]]), r["solver"]


def fastest(repeat: int, run):
    """The result of ``run()`` (a tuple whose first item is its seconds) with the least time of ``repeat``
    runs: on a shared machine the fastest run is the one least disturbed."""
    return min((run() for _ in range(max(1, repeat))), key=lambda r: r[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=int, default=20000)
    ap.add_argument("--modes", type=int, default=30)
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES)
    ap.add_argument("--skip", nargs="*", default=[], help="candidate names (substrings) not to run")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each row; the fastest is reported")
    args = ap.parse_args(argv)
    from freefree.analysis import prepare
    from freefree.factor import choose_backend
    print(f"default backend as installed: {choose_backend('auto')}")
    for fam in args.families:
        case = family_for_dofs(fam, args.dofs)
        em = prepare(case.model, case.erd)
        t_ff, lam, info = fastest(args.repeat, lambda: freefree(em, args.modes, "auto"))
        sigma = info["shift"]
        t_sp, w = fastest(args.repeat, lambda: scipy_default(case, args.modes, sigma))
        rows = [("scipy eigsh default (baseline)", t_sp, None, None)]
        diff = float(np.max(np.abs(lam - w) / np.maximum(np.abs(w), 1.0)))
        rows.append((f"freefree as installed ({info['backend']})", t_ff, info, diff))
        for name, make in candidates().items():
            if any(s in name for s in args.skip):
                continue
            t, lam_c, info_c = fastest(args.repeat, lambda: freefree(em, args.modes, make))
            rows.append((name, t, info_c, float(np.max(np.abs(lam_c - w) / np.maximum(np.abs(w), 1.0)))))
        best = min(t for name, t, _, _ in rows[2:])
        print(f"\n{fam}: {em.M.shape[0]} ERD DOF, {args.modes} modes, shift {sigma:.4g}")
        print("| factorization | seconds | vs scipy default | vs best | factor nnz (M) | factor s | block passes "
              "| max eigenvalue difference |")
        print("|---|---|---|---|---|---|---|---|")
        for name, t, inf, d in rows:
            nnz = "" if not inf or inf.get("factor_nnz") is None else f"{inf['factor_nnz'] / 1e6:.1f}"
            fs = "" if not inf else f"{inf.get('factor_seconds', 0):.2f}"
            bp = "" if not inf else str(inf.get("block_passes", ""))
            print(f"| {name} | {t:.2f} | {t_sp / t:.2f}x faster | {t / best:.2f} | {nnz} | {fs} | {bp} | "
                  f"{'' if d is None else f'{d:.1e}'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
