"""Generic launcher in flight: pendulum modes, control, payload interface force.

The model is :func:`freefree.builders.launcher.generic_launcher` (inputs table in its module docstring): a
core stage with a LOX tank above an LH2 tank (liquids riding on the core's cross-sections), two strap-on
boosters on stiff connections at two stations, an upper composite and a 5 t payload on a 4-grid interface ring
as a Craig-Bampton model. Flight event thrust/mass = 4.5 g: the dead-load K^g of every beam comes from the
equilibrated axial force distribution.

Everything goes through freefree.analysis (prepare / analyse_case, the job code path) and freefree.frf:

1. the ERD K_rr of the lateral rotations against -sum int N dz - sum m_liq a (z_cg - z_bottom);
2. the uncontrolled pendulum modes (K and K + K^g_dead) and the controlled eigen table (mode, Hz, type, fluid
   kinetic-energy fraction);
3. the payload interface lateral force Fx (resultant of the ring's boundary forces from the CB rows,
   F_b = [M_bb M_bq] xdd + [K_bb K_bq] x, plus the reduced K^g rows with prestress) per unit lateral force
   at the core engine node (grid 1, x), 1-54 Hz, 1 % modal damping on every system mode, modal superposition
   with residual vectors; K and K + K^g_dead, each with and without control; the comparison block and an SVG.
   A direct solve (structural damping g = 0.02) checks the modal one at a few frequencies.

Run:  python examples/launcher.py [plot.svg] [--mesh n]     (default examples/launcher_iface_force.svg, n = 3)
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.builders.launcher import generic_launcher
from freefree.modelcheck import check_cb, check_model

try:
    from freefree import frf
except ImportError:          # the frequency response module is optional here
    frf = None

F_LO, F_HI, ZETA = 1.0, 54.0, 0.01
N_MODES = 220                # all sloshing modes plus the structural ones well above 54 Hz


def eigen_table(result, title, max_fluid=6, f_max=60.0):
    print(f"\n{title}")
    print(f"{'mode':>4} {'f [Hz]':>12} {'eigenvalue':>13} {'type':>10} {'fluid KE':>9}")
    shown_fluid, hidden = 0, []
    for m in result["modes"]:
        if m["frequency_hz"] > f_max:
            break
        if m["type"] == "fluid":
            shown_fluid += 1
            if shown_fluid > max_fluid:
                hidden.append(m["frequency_hz"])
                continue
        print(f"{m['mode']:>4} {m['frequency_hz']:>12.6g} {m['eigenvalue']:>13.5g} {m['type']:>10} "
              f"{abs(m.get('fluid_energy_fraction', float('nan'))):>9.3f}")
    if hidden:
        print(f"     ... {len(hidden)} further fluid (sloshing) modes from {min(hidden):.4g} to {max(hidden):.4g} Hz "
              "not listed")


def main(svg_path: str = "examples/launcher_iface_force.svg", mesh: int = 3):
    t0 = time.perf_counter()
    L = generic_launcher(fluid_mesh=mesh)
    a = L.acceleration
    print(f"generic launcher, thrust/mass = {a / 9.81:.2f} g (a = {a:.4g} m/s^2), {L.model.dofs.size} DOF "
          f"({len(L.model.fluid_set)} free-surface), built in {time.perf_counter() - t0:.2f} s")
    for k, v in L.component_masses.items():
        print(f"  {k:<16} {v:>10.1f} kg")
    print(f"  {'total':<16} {L.total_mass:>10.1f} kg, c.g. z = {L.info['cg'][2]:.4f} m")
    for k, (T, z) in L.thrust.items():
        print(f"  thrust {k:<10} {T / 1e6:8.4f} MN at z = {z:g} m")
    print(f"  booster net force into the core at the forward attachment: "
          f"{L.info['booster_net_force'][21.0] / 1e6:.4f} MN each")
    ax = L.axial["axis"]
    print("  core/upper-composite axial force N [MN] at z = 0.5, 2.5, 20.5, 21.5, 29.5, 35.5 m: "
          + ", ".join(f"{ax.at(z) / 1e6:.3f}" for z in (0.5, 2.5, 20.5, 21.5, 29.5, 35.5)))
    print(f"  payload CB: {L.payload.cb.n_boundary} boundary DOF, {L.payload.cb.n_q} fixed-interface modes, "
          f"first {', '.join(f'{f:.2f}' for f in L.payload.cb.frequencies_hz[:4])} Hz")

    dry = check_model(L.dry.K, L.dry.M, L.dry.dofs, point=(0, 0, 0), name="launcher, dry")
    pay = check_cb(L.payload.cb)
    print(f"\nmodel checks: dry launcher ok = {dry['ok']} (mass {dry['rigid_body_mass']['mass'][0]:.1f} kg, "
          f"c.g. z {dry['rigid_body_mass']['cg'][2]:.4f} m, "
          f"max rigid {dry['free_free']['max_rigid_frequency_hz']:.2e} Hz, "
          f"first elastic {dry['free_free']['frequencies_hz'][6]:.3f} Hz)\n  payload CB ok = {pay['ok']} "
          f"(mass {pay['rigid_body_mass']['mass'][0]:.1f} kg, "
          f"c.g. {pay['rigid_body_mass']['cg'][2]:.4f} m above the ring, "
          f"max rigid {pay['free_free']['max_rigid_frequency_hz']:.2e} Hz)")
    for m in dry["messages"] + pay["messages"]:
        print("  !", m)

    em = prepare(L.model, L.erd)
    rbm = em.rigid_body_mass
    print(f"ERD rigid-body mass (wet): {rbm.mass[0]:.1f} kg, c.g. z = {rbm.cg[2]:.4f} m, "
          f"I_cg diag = {np.round(np.diag(rbm.inertia_cg), 0).tolist()} kg m^2")
    exp = L.expected_alpha()
    for case, ps, ref in (("K", [], exp["liquids_only"]), ("K + K^g_dead", ["dead"], exp["total"])):
        rr = em.stiffness(ps)[0].rr
        print(f"  {case:<13} K_rr(rx, ry) = {rr[3, 3]:.6e}, {rr[4, 4]:.6e} N m/rad; expected {ref:.6e}")
    print(f"  expected K + K^g_dead: beams -sum int N dz = {exp['beams']:.6e}, liquids {exp['liquids']:.6e}; "
          f"exact sum T z_T - m a z_cg = {exp['exact_dead_load']:.6e}")

    eig = EigenSettings(n_modes=N_MODES, method="dense")
    cases = [("K, no control", [], False), ("K, control", [], True),
             ("K+Kg_dead, no control", ["dead"], False), ("K+Kg_dead, control", ["dead"], True)]
    results = {}
    for name, ps, ctrl in cases:
        results[name] = analyse_case(em, CaseSpec(name=name, prestress=ps, control=ctrl), eig)

    print("\nuncontrolled pendulum modes (unstable, lambda < 0):")
    for name in ("K, no control", "K+Kg_dead, no control"):
        r = results[name]
        for m in r["modes"]:
            if m["type"] == "unstable":
                e = m["effective_mass_fraction"]
                axis = "rx" if e["4"] > e["5"] else "ry"
                print(f"  {name:<22} mode {m['mode']:>2}: lambda = {m['eigenvalue']:.5g} rad^2/s^2, "
                      f"{m['frequency_hz']:.4f} Hz (unstable), rotation {axis}")
        print(f"  {name:<22} rigid-subspace eigenvalues: "
              + ", ".join(f"{v:.4g}" for v in r["rigid_subspace_eigenvalues"]))
    for name in ("K, control", "K+Kg_dead, control"):
        r = results[name]
        ms = np.array(r["control"]["moment_stiffness"])
        print(f"  {name:<22} control moment stiffness rx, ry = {ms[3, 3]:.5e}, {ms[4, 4]:.5e} N m/rad; "
              f"max rigid {r['max_rigid_frequency_hz']:.2e} Hz ({len(r['rigid_mode_frequencies_hz'])} rigid); "
              f"solve {r['seconds']:.2f} s")

    eigen_table(results["K+Kg_dead, control"], "controlled eigen table, K + K^g_dead (up to 60 Hz)")
    print("\nstructural modes, controlled: K vs K + K^g_dead [Hz]")
    sk = [m for m in results["K, control"]["modes"] if m["type"] == "structural"][:14]
    sd = [m for m in results["K+Kg_dead, control"]["modes"] if m["type"] == "structural"][:14]
    for a_, b_ in zip(sk, sd):
        fa, fb = a_["frequency_hz"], b_["frequency_hz"]
        print(f"  {fa:9.4f}  {fb:9.4f}  ({(fb / fa - 1) * 100:+6.2f} %)")

    if frf is None:
        print("\nfreefree.frf is not available: stopping at the eigen tables")
        return results, None

    # ---- frequency response of the payload interface lateral force ----
    n = L.model.dofs.size
    row = L.model.dofs.index(L.engine_grid, 1)
    F = frf.erd_load(em.X, em.m_rows, n, [row], [1.0])
    nat = [m["frequency_hz"] for m in results["K+Kg_dead, control"]["modes"] + results["K, control"]["modes"]
           if m["type"] == "structural"]
    grid = frf.frequency_grid(F_LO, F_HI, count=400, clustered_about=nat, damping=ZETA)
    series, per_case = [], []
    for name, ps, ctrl in cases:
        r = results[name]
        sol = r.solution
        K = em.stiffness(ps)[0]
        if ctrl:
            K = K.with_rr(np.array(r["control"]["krr_after"]))
        zeta = frf.modal_damping(np.sqrt(np.abs(np.real(sol.eigenvalues))) / (2 * np.pi), modal=ZETA)
        out = frf.otm_output("payload interface Fx", L.interface_force_otm(ps), n, unit="N/N")
        rec = frf.recovery([out], em.X, em.m_rows)
        resp = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, grid, zeta, residual_vectors=True)
        vals = resp.recover(rec)
        curves = frf.output_curves([out], vals, grid)
        per_case.append((name, curves))
        series.append((name, grid, np.abs(vals[0][0])))
        # direct check (structural damping), a few frequencies
        fchk = np.linspace(5.0, 50.0, 10)
        mod_g = frf.modal_response(sol.eigenvalues, sol.vectors, em.M, K, F, fchk,
                                   np.zeros(sol.eigenvalues.size), residual_vectors=True,
                                   structural_g=2 * ZETA).recover(rec)[0][0]
        dir_g, _ = frf.direct_response(K, em.M, F, fchk, rec, structural_g=2 * ZETA)
        err = np.max(np.abs(mod_g - dir_g[0][0])) / np.max(np.abs(dir_g[0][0]))
        print(f"  {name:<22} modes used {resp.info['modes_used']}, residual vectors "
              f"{resp.info['residual_vectors_used']}; modal vs direct (g = {2 * ZETA}) max rel. diff {err:.2e}")
    comp = frf.comparison(per_case)
    print(f"\ncomparison block (reference case: {comp['reference_case']}), {grid.size} frequencies "
          f"{F_LO:g}-{F_HI:g} Hz, zeta = {ZETA}")
    for o in comp["outputs"]:
        print(f"  {o['name']} ({o['quantity']}) [N per N of lateral engine force]")
        for c in o["cases"]:
            pk = c["peak"]
            df = c["frequency_change_percent"]
            dm = c["magnitude_change_percent"]
            peaks = ", ".join(f"{p['frequency_hz']:.2f} Hz: {p['magnitude']:.3g}" for p in c["peaks"])
            print(f"    {c['case']:<22} peak {pk['frequency_hz']:7.3f} Hz  |Fx| {pk['magnitude']:.4g}   "
                  f"change f {'' if df is None else f'{df:+.2f} %'}, |F| {'' if dm is None else f'{dm:+.2f} %'}")
            print(f"      local peaks: {peaks}")
    svg = frf.plot_svg("payload interface lateral force Fx per unit lateral engine force", series, unit="N/N",
                       quantity="Fx")
    os.makedirs(os.path.dirname(os.path.abspath(svg_path)), exist_ok=True)
    with open(svg_path, "w") as fh:
        fh.write(svg)
    print(f"\nplot written to {svg_path}; total {time.perf_counter() - t0:.1f} s")
    return results, comp


if __name__ == "__main__":
    args = sys.argv[1:]
    mesh = 3
    if "--mesh" in args:
        i = args.index("--mesh")
        mesh = int(args[i + 1])
        del args[i:i + 2]
    main(args[0] if args else "examples/launcher_iface_force.svg", mesh)
