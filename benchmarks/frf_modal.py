"""Benchmark: modal frequency response (freefree.frf) next to pyyeti's SolveUnc, and a direct sparse FRF.

    python benchmarks/frf_modal.py                         # modal: 500 modes x 2000 frequencies x 20 outputs
    python benchmarks/frf_modal.py --direct 50000 --direct-freqs 3     # + direct FRF of a ~50k-DOF solid
    python benchmarks/frf_modal.py --direct 20000 --backends pardiso superlu --workers 1 2
    python benchmarks/frf_modal.py --coupled-modes 200 --coupled-freqs 264    # the coupled rows' size

Modal problem (random, fixed seed): an ERD system of 500 DOF (R = 6) whose modes are the unit vectors, 6 rigid
modes (lambda = 0) and 494 elastic ones between 1 and 2000 Hz, zeta between 0.5 % and 5 %, one complex load
vector, 20 acceleration outputs through a dense random OTM. Rows:
- freefree modal_response + recover: eta_i = phi_i'F / (lambda_i - w^2 + 2 i zeta_i w_i w), then
  (S Phi) eta and the factor -w^2 (the code path of a job);
- pyyeti SolveUnc(m, b, k) (diagonal, uncoupled) + fsolve(P, freq) on the same modal equations, then the same
  output matrix applied to its modal accelerations.
The two must agree (max relative difference printed). Times are the best of ``--repeat`` runs, the two codes
interleaved.

Coupled modal problem (random, fixed seed): ``--coupled-modes`` modes, 3 rigid ones uncoupled (lambda = 0), 3
rigid ones (lambda ~ 1e-14) and 90 % of the elastic ones coupled by a dense symmetric PSD viscous C_off (the
frequency-dependent modal damping of Craig-Bampton parts couples so), ``--coupled-freqs`` frequencies, g = 0
(real state matrix) and g = 0.02 (complex). Rows: the modal coordinates by the dense solve per frequency
(the baseline, 1.00x) and by the state-space reduction (freefree/frf/coupled.py: eigendecomposition once,
checked, then a product per frequency), as ratios to the baseline of the same run, with the cost of the
reduction's set-up in per-frequency solves (what ``EIGEN_COST_SOLVES`` of freefree/frf/coupled.py is from).

Direct problem: a free-free hexahedral block (benchmarks/models.py), ERD-transformed (6 ERD components,
3-2-1 c-set), elastic K with structural damping g = 0.02, a unit force at a top corner, 20 outputs; one
factorization per frequency (bordered Schur, see freefree/frf/direct.py). ``--workers 2`` solves the grid split by
frequency_chunks in two processes and checks the joined result is identical to the one-process run (every
worker with the same ``--threads``: a threaded factorization rounds differently with another thread count).
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from freefree import frf  # noqa: E402
from freefree.erd import Bordered  # noqa: E402


def modal_problem(n_modes: int = 500, n_freq: int = 2000, n_out: int = 20, n_rigid: int = 6, seed: int = 7):
    rng = np.random.default_rng(seed)
    R = 6
    n = n_modes
    f_el = np.sort(rng.uniform(1.0, 2000.0, n - n_rigid))
    lam = np.concatenate([np.zeros(n_rigid), (2 * np.pi * f_el) ** 2])
    zeta = np.concatenate([np.zeros(n_rigid), rng.uniform(0.005, 0.05, n - n_rigid)])
    eye = sp.identity(n - R, format="csr")
    M = Bordered(np.eye(R), np.zeros((R, n - R)), np.zeros((n - R, R)), eye)
    K = Bordered(np.diag(lam[:R]), np.zeros((R, n - R)), np.zeros((n - R, R)), sp.diags(lam[R:], format="csr"))
    vectors = np.eye(n)
    F = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    freqs = np.linspace(0.5, 2500.0, n_freq)
    # an N = n-DOF "absolute" model: X (N x R) and m rows give the ERD map; the OTM acts on absolute accelerations
    X = sp.csr_matrix(rng.standard_normal((n, R)))
    m_rows = np.arange(R, n)
    otm = rng.standard_normal((n_out, n))
    return dict(lam=lam, zeta=zeta, M=M, K=K, vectors=vectors, F=F, freqs=freqs, X=X, m_rows=m_rows, otm=otm)


def best_of(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_modal(repeat: int) -> list[tuple[str, float, str]]:
    p = modal_problem()
    rec = frf.recovery([frf.otm_output("iface", p["otm"], p["otm"].shape[1], "acceleration")], p["X"], p["m_rows"])

    def ours():
        r = frf.modal_response(p["lam"], p["vectors"], p["M"], p["K"], p["F"], p["freqs"], p["zeta"])
        return r.recover(rec)[0]

    SB = np.asarray(rec.S @ p["vectors"])      # the same output matrix on the modal coordinates

    def pyyeti_run():
        from pyyeti import ode
        w = np.sqrt(p["lam"])
        ts = ode.SolveUnc(np.ones(p["lam"].size), 2.0 * p["zeta"] * w, p["lam"])
        force = np.outer(p["vectors"].T @ p["F"], np.ones(p["freqs"].size))
        sol = ts.fsolve(force, p["freqs"], incrb="dva")
        return SB @ sol.a

    rows = []
    try:
        import pyyeti  # noqa: F401
        runs = (ours, pyyeti_run)
    except ImportError:
        runs = (ours,)
    best = [np.inf] * len(runs)
    results = [None] * len(runs)
    for _ in range(repeat):           # interleaved, so that both see the same load on a shared machine
        for i, fn in enumerate(runs):
            t, results[i] = best_of(fn, 1)
            best[i] = min(best[i], t)
    t_ours, y_ours = best[0], results[0]
    rows.append(("freefree modal_response + recover", t_ours, ""))
    try:
        if len(runs) < 2:
            raise ImportError
        t_py, y_py = best[1], results[1]
        diff = float(np.abs(y_ours - y_py).max() / np.abs(y_py).max())
        rows.append(("pyyeti SolveUnc + fsolve + same OTM", t_py, f"max rel. diff {diff:.1e}"))
        rows[0] = (rows[0][0], t_ours, f"{t_py / t_ours:.1f}x faster than pyyeti")
        if diff > 1e-10:
            raise SystemExit(f"freefree and pyyeti disagree: {diff:.3e}")
    except ImportError:
        rows.append(("pyyeti SolveUnc", float("nan"), "pyyeti not installed"))
    return rows


# ---- coupled modal equations --------------------------------------------------------------------
def coupled_problem(n_modes: int = 200, seed: int = 11):
    rng = np.random.default_rng(seed)
    n_el = n_modes - 6
    lam = np.concatenate([np.zeros(3), rng.uniform(-1, 1, 3) * 1e-14,
                          (2 * np.pi * np.sort(rng.uniform(5.0, 150.0, n_el))) ** 2])
    zeta = np.concatenate([np.zeros(6), rng.uniform(0.005, 0.03, n_el)])
    coupled = np.zeros(n_modes, bool)
    coupled[3:6] = True
    coupled[6 + rng.permutation(n_el)[:int(0.9 * n_el)]] = True
    B = np.zeros((n_modes, n_modes))
    B[coupled] = rng.standard_normal((coupled.sum(), n_modes)) * 0.3
    C = B @ B.T
    p = rng.standard_normal(n_modes) + 1j * rng.standard_normal(n_modes)
    return lam, zeta, C, p


def bench_coupled(repeat: int, n_modes: int, n_freq: int) -> list[tuple[str, float, str]]:
    from freefree.frf.coupled import EIGEN_COST_SOLVES
    from freefree.frf.modal import ModalBasis, ModalResponse
    lam, zeta, C, p = coupled_problem(n_modes)
    d = np.diag(C).copy()
    basis = ModalBasis(lam, np.eye(n_modes), zeta, n_modes, 0)
    freqs = np.linspace(30.0, 54.0, n_freq)
    rows = []
    for g in (0.0, 0.02):
        def run(method, g=g):
            r = ModalResponse(basis, p, freqs, g, C - np.diag(d), d, {}, coupled_method=method)
            return r.coordinates(), r
        def setup(g=g):
            ModalResponse(basis, p, freqs, g, C - np.diag(d), d, {}, coupled_method="state-space eigen").coupled()
        best = {"per-frequency": np.inf, "state-space eigen": np.inf, "setup": np.inf}
        out = {}
        for _ in range(repeat):            # interleaved, so that both see the same load on a shared machine
            for method in ("per-frequency", "state-space eigen"):
                t, out[method] = best_of(lambda: run(method), 1)
                best[method] = min(best[method], t)
            best["setup"] = min(best["setup"], best_of(setup, 1)[0])
        eta_ref, (eta, r) = out["per-frequency"][0], out["state-space eigen"]
        diff = float(np.abs(eta - eta_ref).max() / np.abs(eta_ref).max())
        base = best["per-frequency"]
        kind = "real" if g == 0 else "complex"
        head = f"coupled {r.info['coupled_modes']} of {n_modes} modes x {n_freq} freqs, g = {g:g} ({kind} Mx)"
        rows.append((f"{head}: per-frequency solve", base, "1.00x (baseline)"))
        rows.append((f"{head}: state-space eigen", best["state-space eigen"],
                     f"{base / best['state-space eigen']:.2f}x faster, max rel. diff {diff:.1e}, "
                     f"set-up = {best['setup'] / (base / n_freq):.0f} per-frequency solves "
                     f"(EIGEN_COST_SOLVES {EIGEN_COST_SOLVES[g != 0]})"))
        if r.info["coupled_solver"] != "state-space eigen" or diff > 1e-10:
            raise SystemExit(f"state-space reduction not taken or off: {r.info}, {diff:.3e}")
    return rows


# ---- direct ---------------------------------------------------------------------------------------
_DIRECT: dict = {}


def direct_problem(n_dof: int):
    from benchmarks.models import hex_block_for_dofs
    from freefree.analysis import ErdSettings, Model, prepare
    from freefree.dofsets import DofTable
    s = hex_block_for_dofs(n_dof)
    dofs = DofTable(s.grid, s.component, s.xyz)
    lx, ly = s.xyz[:, 0].max(), s.xyz[:, 1].max()
    em = prepare(Model(dofs, s.M, s.K), ErdSettings((lx / 2, ly / 2, 0.0), (1, 2, 3, 4, 5, 6), s.cset))
    top = int(s.grid[-1])
    F = frf.excitation_load(dofs, em.X, em.m_rows, [{"dof": [top, 1], "amplitude": 1.0},
                                                     {"dof": [top, 2], "amplitude": 0.5, "phase_deg": 90}])
    step = max(1, dofs.size // 20)
    outs = [frf.otm_output("acc", sp.csr_matrix((np.ones(20), (np.arange(20), np.arange(20) * step)),
                                                shape=(20, dofs.size)), dofs.size, "acceleration")]
    rec = frf.recovery(outs, em.X, em.m_rows)
    return em, F, rec


def _direct_chunk(args):
    n_dof, freqs, backend, threads = args
    from threadpoolctl import threadpool_limits
    if n_dof not in _DIRECT:
        _DIRECT[n_dof] = direct_problem(n_dof)
    em, F, rec = _DIRECT[n_dof]
    with threadpool_limits(limits=threads):
        return frf.direct_frf(em.K, em.M, F, freqs, structural_g=0.02, recovery_matrix=rec.S, backend=backend)


def bench_direct(n_dof: int, n_freq: int, backends: list[str], workers: list[int],
                 threads: int = 1) -> list[tuple[str, float, str]]:
    em, F, rec = direct_problem(n_dof)
    _DIRECT[n_dof] = (em, F, rec)
    n = em.K.shape[0]
    freqs = np.linspace(50.0, 500.0, n_freq)
    rows, ref = [], None
    for backend in backends:
        for nw in workers:
            t0 = time.perf_counter()
            if nw == 1:
                Z = _direct_chunk((n_dof, freqs, backend, threads))
            else:            # same thread count per worker: a threaded factorization rounds by thread count
                chunks = frf.frequency_chunks(freqs, nw)
                with ProcessPoolExecutor(nw) as ex:
                    parts = list(ex.map(_direct_chunk, [(n_dof, c, backend, threads) for c in chunks]))
                Z = np.concatenate(parts, axis=-1)
            dt = time.perf_counter() - t0
            note = ""
            if ref is None:
                ref = Z
            else:
                d = float(np.abs(Z - ref).max() / np.abs(ref).max())
                note = "identical" if d == 0 else f"max rel. diff {d:.1e}"
            rows.append((f"direct {n} DOF, {backend}, {nw} worker(s) x {threads} thread(s), {n_freq} freqs",
                         dt / n_freq,
                         f"s per frequency {note}".strip()))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--direct", type=int, default=0, help="DOF of the direct-FRF solid model (0: skip)")
    ap.add_argument("--direct-freqs", type=int, default=3)
    ap.add_argument("--backends", nargs="+", default=["auto"])
    ap.add_argument("--workers", nargs="+", type=int, default=[1])
    ap.add_argument("--threads", type=int, default=1, help="BLAS/MKL threads per worker (all rows alike)")
    ap.add_argument("--coupled-modes", type=int, default=200, help="modes of the coupled modal problem (0: skip)")
    ap.add_argument("--coupled-freqs", type=int, default=264)
    a = ap.parse_args()
    rows = bench_modal(a.repeat)
    print("modal FRF: 500 modes x 2000 frequencies x 20 outputs (seconds, best of %d)" % a.repeat)
    print(f"| {'code path':<44} | {'seconds':>9} | note")
    print(f"|{'-' * 46}|{'-' * 11}|------")
    for name, t, note in rows:
        print(f"| {name:<44} | {t:9.4f} | {note}")
    if a.coupled_modes:
        rows = bench_coupled(a.repeat, a.coupled_modes, a.coupled_freqs)
        print(f"\ncoupled modal coordinates (seconds, best of {a.repeat}; compare the ratios, not the seconds)")
        print(f"| {'code path':<92} | {'seconds':>9} | note")
        print(f"|{'-' * 94}|{'-' * 11}|------")
        for name, t, note in rows:
            print(f"| {name:<92} | {t:9.4f} | {note}")
    if a.direct:
        from freefree.factor import choose_backend
        backends = [choose_backend(b) for b in a.backends]
        rows = bench_direct(a.direct, a.direct_freqs, backends, a.workers, a.threads)
        print("\ndirect FRF (seconds per frequency)")
        print(f"| {'case':<72} | {'s/freq':>9} | note")
        print(f"|{'-' * 74}|{'-' * 11}|------")
        for name, t, note in rows:
            print(f"| {name:<72} | {t:9.3f} | {note}")


if __name__ == "__main__":
    main()
