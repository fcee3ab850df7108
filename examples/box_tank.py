"""The paper's box tank (docs/method.md section 8): rigid walls and flexible 1 mm aluminium shell walls.

Closed box 0.2 x 0.2 x 0.25 m, water (1000 kg/m^3) to 0.2 m, g = 9.81 m/s^2, ERD point in the middle of the
bottom, the bottom rim as the c-set (freefree.builders.box_tank):

- rigid walls: the liquid on a grid at the bottom centre (coupling 1) carrying the walls' rigid mass;
- flexible walls: the six walls as flat shell quads (membrane + MITC4 bending) on the liquid mesh's lines, the
  liquid on the wet nodes (coupling 3).

Prints the uncontrolled ERD K_rr (expected diag(0, 0, 0, -7.848, -7.848, 0)), the eigen tables without and with
pendulum-mode control for both, typed rigid / unstable / fluid / structural with the fluid kinetic-energy
fraction, the lateral (x-z plane) modes of both against the semi-analytical potential-flow series of the same
free-free tank (freefree.validation.box_tank_series), and the clamped-tank sloshing frequencies against the
closed form g k tanh(k h).

Run:  python examples/box_tank.py [n]      (n: elements across the tank, default 12, the liquid builder's default)
"""
from __future__ import annotations

import sys

import numpy as np

from freefree.analysis import CaseSpec, EigenSettings, prepare, analyse_case
from freefree.builders.box_tank import A, B, FILL, G, flexible_box_tank, rigid_box_tank
from freefree.validation.box_tank_series import box_tank_lateral_series, lateral_family_hz


def table(rows, title, n_show=24):
    print(f"\n{title}")
    print(f"{'mode':>4} | {'rigid walls: Hz':>15} {'type':>10} | {'flexible walls: Hz':>18} {'type':>10} {'fluid KE':>8}")
    for k in range(min(n_show, len(rows[0]), len(rows[1]))):
        r, f = rows[0][k], rows[1][k]
        print(f"{k + 1:>4} | {r['frequency_hz']:>15.4f} {r['type']:>10} | {f['frequency_hz']:>18.4f} {f['type']:>10} "
              f"{f.get('fluid_energy_fraction', float('nan')):>8.3f}")


def lateral_table(results):
    """The x-z plane modes beside the potential-flow series (the paper's own eigenvalues are not public)."""
    free, ctrl = box_tank_lateral_series(A, B, FILL), box_tank_lateral_series(A, B, FILL, control=True)
    rows = [("pendulum mode (unstable), no control", free.frequencies_hz[0], 0, "free"),
            ("1st lateral sloshing, no control", free.frequencies_hz[2], 1, "free"),
            ("2nd lateral sloshing, no control", free.frequencies_hz[3], 2, "free"),
            ("1st lateral sloshing, control", ctrl.frequencies_hz[2], 0, "control"),
            ("2nd lateral sloshing, control", ctrl.frequencies_hz[3], 1, "control")]
    fam = {(w, c): lateral_family_hz(results[w][c]["modes"]) for w in ("rigid", "flexible") for c in ("free", "control")}
    print("\nx-z plane modes [Hz]: potential-flow series vs freefree (gap: mesh density; walls)")
    print(f"{'':38} {'series':>8} {'rigid walls':>16} {'flexible walls':>16}")
    for label, ref, k, case in rows:
        r, f = fam[("rigid", case)][k], fam[("flexible", case)][k]
        print(f"{label:38} {ref:8.4f} {r:8.4f} ({(r / ref - 1) * 100:+.2f} %) {f:8.4f} ({(f / ref - 1) * 100:+.2f} %)")


def main(n: int = 12):
    tanks = {"rigid": rigid_box_tank(n=n), "flexible": flexible_box_tank(n=n)}
    results = {}
    for name, tank in tanks.items():
        em = prepare(tank.model, tank.erd)
        eig = EigenSettings(n_modes=min(len(tank.model.fluid_set) + 40, em.M.shape[0]))   # all sloshing + walls
        results[name] = {"free": analyse_case(em, CaseSpec("no control", [], False), eig),
                         "control": analyse_case(em, CaseSpec("control", [], True), eig)}
        K = em.stiffness([])[0]
        print(f"{name} walls: {tank.model.dofs.size} DOF ({len(tank.model.fluid_set)} free-surface), liquid "
              f"{tank.liquid.liquid_mass:.4g} kg; uncontrolled K_rr diagonal "
              f"{np.round(np.diag(K.rr), 4).tolist()} (published diag(0, 0, 0, -7.848, -7.848, 0))")
        ctrl = results[name]["control"]
        print(f"  control moment stiffness rx, ry: {ctrl['control']['moment_stiffness'][3][3]:.4f}, "
              f"{ctrl['control']['moment_stiffness'][4][4]:.4f} N m; max rigid frequency "
              f"{ctrl['max_rigid_frequency_hz']:.2e} Hz")
    for case in ("free", "control"):
        table([results["rigid"][case]["modes"], results["flexible"][case]["modes"]],
              f"free-free, {'no control' if case == 'free' else 'pendulum-mode control'}")
    walls = [m["frequency_hz"] for m in results["flexible"]["control"]["modes"] if m["type"] == "structural"]
    print(f"\nwall (structural) modes of the flexible tank, controlled: {', '.join(f'{f:.2f}' for f in walls[:8])} Hz")
    lateral_table(results)
    fs = tanks["rigid"].liquid.sloshing_frequencies_hz(12)
    ks = sorted({round(np.pi * np.hypot(i / A, j / B), 12) for i in range(5) for j in range(5) if i + j})
    seen = []
    for v in fs:
        if not seen or abs(v - seen[-1]) > 1e-4 * v:
            seen.append(v)
    print("\nclamped tank sloshing: f [Hz] closed form vs freefree")
    for k, fv in zip(ks[:4], seen[:4]):
        fc = np.sqrt(G * k * np.tanh(k * FILL)) / (2 * np.pi)
        print(f"  k = {k:8.4f} 1/m: {fc:.4f}  {fv:.4f}  ({(fv / fc - 1) * 100:+.2f} %)")
    return results


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 12)
