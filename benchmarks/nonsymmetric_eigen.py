"""Benchmark: nonsymmetric (follower-prestress) eigen solves, shift-invert on one LU against the baselines.

1. The planar free-free beam of docs/method.md section 8 under a follower compression (K^g + K^cor), ERD point at
   s = 0, c-set at both ends, control on, 10 modes with their left modes (what a modal FRF needs), through
   freefree.analysis (the job code path): LAPACK ggev on the dense system (every pair: the solver before
   the shift-invert path existed, the baseline) against Arnoldi (ARPACK) shift-invert on the sparse LU, with
   and without the refinement of the modes double precision leaves uncertain (freefree.refinement); every
   solver's eigenvalues against the exact ones of the stored pencil (40-digit Newton).
2. A free-free hex block compressed by follower pressures on its end faces (K + K^g + K^cor, nonsymmetric,
   benchmarks/models.py + freefree.builders.pressure), ``--modes`` modes: scipy's ``eigs(K, M, sigma)`` on the
   untransformed model (the baseline) against freefree's job path (Arnoldi, and block Krylov-Schur), and the
   same model's symmetric case (K + K^g, dead load) through freefree, to show what the follower correction
   costs, and the follower case on the factorization of an install without PARDISO (SuperLU).

Each pair is measured in the same run, one after the other.

    python benchmarks/nonsymmetric_eigen.py [--elements 1000] [--dofs 20000] [--modes 30]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def follower_case(n_elements: int):
    from freefree.analysis import ErdSettings, Model, prepare
    from freefree.builders.beam2d import planar_beam
    b = planar_beam(n_elements=n_elements, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    model = Model(b.dofs, b.mass, b.stiffness, {"follower": b.geometric_stiffness["follower"]},
                  b.follower_correction)
    return prepare(model, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (n_elements + 1, 2)]))


def follower_block(n_dof: int, pressure: float = 2.0e7):
    from benchmarks.models import end_faces, hex_block_for_dofs
    from freefree.analysis import ErdSettings, Model, prepare
    from freefree.builders.pressure import pressure_load_stiffness
    from freefree.dofsets import DofTable
    s = hex_block_for_dofs(n_dof, pressure=pressure)
    Kc = pressure_load_stiffness(s.xyz[::3], end_faces(s), pressure)
    lx, ly = s.xyz[:, 0].max(), s.xyz[:, 1].max()
    model = Model(DofTable(s.grid, s.component, s.xyz), s.M, s.K, {"follower": s.KG}, Kc)
    return s, Kc, prepare(model, ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), s.cset))


def timed_case(em, case, settings):
    from freefree.analysis import analyse_case
    t0 = time.perf_counter()
    r = analyse_case(em, case, settings)
    return time.perf_counter() - t0, r


def beam(n_elements: int) -> None:
    import freefree.eigen as eigen
    from freefree.analysis import CaseSpec, EigenSettings
    em = follower_case(n_elements)
    case = CaseSpec("follower", ["follower", "follower_correction"], True)
    # a smaller beam first (imports, first calls of each library), so that no row pays for them
    timed_case(follower_case(max(n_elements // 4, 30)), case, EigenSettings(n_modes=10))
    t_new, r_new = timed_case(em, case, EigenSettings(n_modes=10))
    t_plain, r_plain = timed_case(em, case, EigenSettings(n_modes=10, refine=False))
    ggev_max = eigen.GGEV_MAX
    eigen.GGEV_MAX = 10 ** 9                      # every pair by ggev, unrefined: the path before shift-invert
    try:
        t_old, r_old = timed_case(em, case, EigenSettings(n_modes=10, refine=False))
    finally:
        eigen.GGEV_MAX = ggev_max
    a, p, b = r_new.solution, r_plain.solution, r_old.solution
    diff = np.abs(a.eigenvalues[2:] - b.eigenvalues[2:]) / np.abs(b.eigenvalues[2:])
    K = r_new.stiffness

    def residual(sol):
        V = sol.vectors
        R = K.matvec(V) - em.M.matvec(V) * sol.eigenvalues
        return float(np.max(np.linalg.norm(R, axis=0)[2:] / np.linalg.norm(K.matvec(V), axis=0)[2:]))

    refinement = a.solver.get("refinement", {})
    print(f"\nfollower beam, {em.model.dofs.size} DOF, 10 modes with left modes, control")
    print("| solver | seconds | x faster | max relative residual ||K x - lambda M x|| / ||K x|| |")
    print("|---|---|---|---|")
    print(f"| LAPACK ggev, every pair (baseline) | {t_old:.2f} | 1.0 | {residual(b):.1e} |")
    print(f"| **freefree as installed**: shift-invert, Arnoldi on the sparse LU ({a.solver['backend']}), "
          f"{refinement.get('refined', 0)} modes refined ({refinement.get('seconds', 0.0):.3f} s) | {t_new:.3f} | "
          f"{t_old / t_new:.0f} | {residual(a):.1e} |")
    print(f"| the same without the refinement | {t_plain:.3f} | {t_old / t_plain:.0f} | {residual(p):.1e} |")
    print(f"refinement: {refinement}")
    print(f"eigenvalues (elastic) against ggev: max relative difference {diff.max():.1e}; modes 3-10 differ by "
          f"{', '.join(f'{d:.0e}' for d in diff)}")
    # the exact eigenvalues of the stored pencil (freefree.validation.refined_eigen: Newton from ggev's pairs,
    # residuals in 40-digit arithmetic), by which every solver is judged
    from freefree.validation.refined_eigen import refined_eigenpair
    Kd, Md = K.to_dense(), em.M.to_dense()
    exact = np.array([complex(refined_eigenpair(Kd, Md, b.eigenvalues[i], b.vectors[:, i]).eigenvalue)
                      for i in range(2, 10)])
    print("eigenvalues (elastic) against the exact ones of the stored pencil (40-digit Newton refinement):")
    for name, sol in (("freefree as installed", a), ("without the refinement", p), ("ggev", b)):
        err = np.abs(sol.eigenvalues[2:] - exact) / np.abs(exact)
        print(f"  {name}: max relative error {err.max():.1e} (modes 3-10: {', '.join(f'{e:.0e}' for e in err)})")


def block(n_dof: int, modes: int) -> None:
    import scipy.sparse.linalg as spla
    from threadpoolctl import threadpool_limits
    from freefree.analysis import CaseSpec, EigenSettings
    s, Kc, em = follower_block(n_dof)
    # an eigen-only job asks for the right modes only (left modes come with a modal FRF); both are measured
    settings = EigenSettings(n_modes=modes, method="lanczos", left_vectors=False)
    follower = CaseSpec("follower", ["follower", "follower_correction"], False)
    t_ff, r_ff = timed_case(em, follower, settings)
    t_left, _ = timed_case(em, follower, EigenSettings(n_modes=modes, method="lanczos", left_vectors=True))
    t_blk, r_blk = timed_case(em, follower, EigenSettings(n_modes=modes, method="lanczos", left_vectors=False,
                                                          algorithm="block"))
    t_sym, r_sym = timed_case(em, CaseSpec("dead", ["follower"], False), settings)
    t_slu, r_slu = timed_case(em, follower, EigenSettings(n_modes=modes, method="lanczos", left_vectors=False,
                                                          backend="superlu"))
    sigma = r_ff["solver"]["shift"]
    A = (s.K + s.KG + Kc).tocsc()
    t0 = time.perf_counter()
    with threadpool_limits(1):
        w = spla.eigs(A, k=modes, M=s.M.tocsc(), sigma=sigma, which="LM", return_eigenvectors=False)
    t_sp = time.perf_counter() - t0
    w = w[np.lexsort((w.imag, w.real))]
    lam = r_ff.solution.eigenvalues
    el = slice(6, modes)
    diff = float(np.max(np.abs(lam[el] - w[el]) / np.abs(w[el])))
    diff_blk = float(np.max(np.abs(r_blk.solution.eigenvalues[el] - w[el]) / np.abs(w[el])))
    diff_slu = float(np.max(np.abs(r_slu.solution.eigenvalues[el] - w[el]) / np.abs(w[el])))
    print(f"\nhex block with follower end pressures, {em.M.shape[0]} ERD DOF, {modes} modes, no control")
    print("| solver | seconds | x faster than scipy eigs |")
    print("|---|---|---|")
    print(f"| scipy eigs(K + K^g + K^cor, M, sigma), untransformed (baseline) | {t_sp:.2f} | 1.0 |")
    print(f"| freefree as installed, follower case ({r_ff['solver']['backend']} LU, Arnoldi, right modes) | "
          f"{t_ff:.2f} | {t_sp / t_ff:.2f} |")
    print(f"| freefree, follower case with its left modes too (a modal FRF's need) | {t_left:.2f} | "
          f"{t_sp / t_left:.2f} |")
    print(f"| freefree, follower case, block Krylov-Schur (blocks of {r_blk['solver']['right']['block_size']}) | "
          f"{t_blk:.2f} | {t_sp / t_blk:.2f} |")
    print(f"| freefree, the same model's symmetric case (K + K^g) | {t_sym:.2f} | {t_sp / t_sym:.2f} |")
    print(f"| freefree without PARDISO, follower case (SuperLU LU: METIS, threshold pivoting; factor "
          f"{r_slu['solver']['factor_nnz'] / 1e6:.1f} M entries, PARDISO's {r_ff['solver']['factor_nnz'] / 1e6:.1f} M)"
          f" | {t_slu:.2f} | {t_sp / t_slu:.2f} |")
    print(f"follower / symmetric time: {t_ff / t_sym:.2f}; elastic eigenvalues against eigs: max relative "
          f"difference {diff:.1e} (block Krylov-Schur {diff_blk:.1e}, SuperLU {diff_slu:.1e})")
    rec = r_ff["solver"].get("refinement", {})
    print(f"refinement: {rec.get('refined', 0)} modes refined (largest bound eps kappa_i {rec.get('largest_bound', 0):.0e}"
          f" against the threshold {rec.get('threshold', 0):.0e})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", type=int, default=1000)
    ap.add_argument("--dofs", type=int, default=20000)
    ap.add_argument("--modes", type=int, default=30)
    ap.add_argument("--skip-beam", action="store_true")
    ap.add_argument("--skip-block", action="store_true")
    args = ap.parse_args(argv)
    if not args.skip_beam:
        beam(args.elements)
    if not args.skip_block:
        block(args.dofs, args.modes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
