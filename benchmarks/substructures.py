"""Benchmark: a two-part solid analysed whole and as Craig-Bampton substructures (the CLA workflow).

    python benchmarks/substructures.py [--elements 8 8 24] [--cutoff-hz 3000] [--modes 20]

A free-free hexahedral column (benchmarks/models.py) is built as two blocks that share the mid-height plane:
"lower" (z 0..L/2) and "upper" (L/2..L), each with its dead-load K^g. Rows (one run, same process):

- whole: the two blocks assembled unreduced (freefree.substructures.assemble_system), then per case
  (K, K + K^g, each controlled and not) ERD + control + the lowest modes: the factorization of the full
  system is repeated per case;
- CB: each block reduced once on the shared plane (the lower one also on its c-set grids) to fixed-interface
  modes below ``--cutoff-hz``, K^g reduced with it, the CB models assembled, then the same cases on the small
  system (dense).

Printed: seconds of the reduction and of the cases, and the largest relative error of the CB system's
elastic frequencies below cutoff / 3 against the whole model's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.models import hex_block  # noqa: E402
from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare  # noqa: E402
from freefree.dofsets import DofTable  # noqa: E402
from freefree.substructures import ReduceSettings, SubstructureInput, assemble_system  # noqa: E402

CASES = [("K", [], False), ("K, control", [], True), ("K+Kg", ["dead"], False), ("K+Kg, control", ["dead"], True)]


def two_blocks(nx: int, ny: int, nz: int, length: float = 4.0):
    """(lower, upper) SubstructureInputs sharing the grids of the mid-height plane, and the plane's DOF."""
    half = hex_block(nx, ny, nz // 2, size=(1.0, 1.0, length / 2))
    n_plane = (nx + 1) * (ny + 1)
    n_nodes = half.K.shape[0] // 3
    top = np.arange(n_nodes - n_plane, n_nodes) + 1               # node ids of the lower block's top plane
    lower = SubstructureInput("lower", DofTable(half.grid, half.component, half.xyz), half.K, half.M,
                              {"dead": half.KG})
    # the upper block: the same mesh shifted by L/2 and numbered as the one-piece column's nodes (x fastest,
    # then y, then z): its bottom plane gets the lower's top-plane grid ids
    upper_grid = half.grid + (n_nodes - n_plane)
    xyz = half.xyz + np.array([0.0, 0.0, length / 2])
    upper = SubstructureInput("upper", DofTable(upper_grid, half.component, xyz), half.K, half.M, {"dead": half.KG})
    plane = [(int(g), c) for g in top for c in (1, 2, 3)]
    return lower, upper, plane, half.cset


def run_cases(model, erd, n_modes, method):
    t0 = time.perf_counter()
    em = prepare(model, erd)
    out = [analyse_case(em, CaseSpec(n, ps, c), EigenSettings(n_modes=n_modes, method=method))
           for n, ps, c in CASES]
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--elements", type=int, nargs=3, default=[8, 8, 24])
    ap.add_argument("--cutoff-hz", type=float, default=3000.0)
    ap.add_argument("--modes", type=int, default=20)
    a = ap.parse_args()
    lower, upper, plane, cset = two_blocks(*a.elements)
    erd = ErdSettings((0.0, 0.0, 0.0), (1, 2, 3, 4, 5, 6), cset)

    t0 = time.perf_counter()
    whole = assemble_system([lower, upper])
    t_asm = time.perf_counter() - t0
    t_whole, res_whole = run_cases(whole.model, erd, a.modes, "lanczos")

    t0 = time.perf_counter()
    lower.reduce = ReduceSettings(boundary=plane + [tuple(d) for d in cset], cutoff_hz=a.cutoff_hz)
    upper.reduce = ReduceSettings(boundary=plane, cutoff_hz=a.cutoff_hz, reference_point=(0.0, 0.0, 2.0))
    reduced = assemble_system([lower, upper])
    t_red = time.perf_counter() - t0
    t_cb, res_cb = run_cases(reduced.model, erd, a.modes, "dense")

    n_full, n_cb = whole.model.dofs.size, reduced.model.dofs.size
    err = 0.0
    for rw, rc in zip(res_whole, res_cb):
        fw = np.array([m["frequency_hz"] for m in rw["modes"] if m["type"] == "elastic"])
        fc = np.array([m["frequency_hz"] for m in rc["modes"] if m["type"] == "elastic"])
        k = min(fw.size, fc.size, int(np.sum(fw < a.cutoff_hz / 3)))
        if k:
            err = max(err, float(np.max(np.abs(fc[:k] / fw[:k] - 1))))
    q = [s["cb"]["n_modes"] for s in reduced.summaries.values()]
    print(f"two-block column {a.elements} elements: {n_full} DOF; CB system {n_cb} DOF "
          f"({len(plane)} interface DOF, fixed-interface modes below {a.cutoff_hz:g} Hz: {q[0]} + {q[1]})")
    print("| step | seconds | note")
    print("|---|---|---|")
    print(f"| whole: assemble | {t_asm:.2f} | |")
    print(f"| whole: {len(CASES)} cases (ERD, control, {a.modes} modes, Lanczos) | {t_whole:.2f} | |")
    print(f"| CB: reduce both blocks once, assemble | {t_red:.2f} | |")
    print(f"| CB: {len(CASES)} cases on the CB system (dense) | {t_cb:.2f} | max rel. error below "
          f"{a.cutoff_hz / 3:g} Hz: {err:.1e} |")


if __name__ == "__main__":
    main()
