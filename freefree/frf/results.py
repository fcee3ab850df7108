"""Results of a frequency response: resonance peaks and their matching between cases, JSON-ready curves, the
comparison of cases, CSV text, SVG plots and the case result's ``frf`` block.
"""
from __future__ import annotations

import html
import io
import math
from typing import Sequence

import numpy as np

from ..errors import InputError
from .outputs import Output


def local_peaks(freqs_hz: np.ndarray, magnitude: np.ndarray, max_peaks: int = 10) -> list[dict]:
    """The ``max_peaks`` largest resonance peaks: interior local maxima (above the left neighbour, not
    below the right one), sorted by frequency. The ends of the grid are not resonances and are left out."""
    m = np.asarray(magnitude, dtype=float)
    f = np.asarray(freqs_hz, dtype=float)
    if m.size < 3:
        return []
    idx = 1 + np.flatnonzero((m[1:-1] > m[:-2]) & (m[1:-1] >= m[2:]))
    idx = idx[np.argsort(-m[idx], kind="stable")][:max_peaks]
    idx = np.sort(idx)
    return [{"frequency_hz": float(f[i]), "magnitude": float(m[i])} for i in idx]


MAX_PEAK_SHIFT = 2.0      # a resonance is matched to one at most this factor away in frequency


def matched_peaks(reference: Sequence[dict], peaks: Sequence[dict], max_shift: float = MAX_PEAK_SHIFT) -> list[dict]:
    """Each reference resonance paired with a resonance of another case, one to one: the pairs are taken
    closest first (in log frequency), each peak used once, and none farther than a factor ``max_shift``; a
    reference resonance left without a partner gets None. With the change of frequency and magnitude in %:
    how an analyst reads a shifted, lowered peak."""
    pairs = sorted((abs(np.log(p["frequency_hz"] / r["frequency_hz"])), i, j)
                   for i, r in enumerate(reference) for j, p in enumerate(peaks))
    partner: dict[int, int] = {}
    used: set[int] = set()
    for dist, i, j in pairs:
        if dist > np.log(max_shift):
            break
        if i not in partner and j not in used:
            partner[i] = j
            used.add(j)
    out = []
    for i, r in enumerate(reference):
        if i not in partner:
            out.append({"reference_hz": r["frequency_hz"], "reference_magnitude": r["magnitude"],
                        "frequency_hz": None, "magnitude": None,
                        "frequency_change_percent": None, "magnitude_change_percent": None})
            continue
        p = peaks[partner[i]]
        out.append({"reference_hz": r["frequency_hz"], "reference_magnitude": r["magnitude"],
                    "frequency_hz": p["frequency_hz"], "magnitude": p["magnitude"],
                    "frequency_change_percent": _pct(p["frequency_hz"], r["frequency_hz"]),
                    "magnitude_change_percent": _pct(p["magnitude"], r["magnitude"])})
    return out


def curve(name: str, quantity: str, freqs_hz: np.ndarray, values: np.ndarray, unit: str = "") -> dict:
    """A JSON-ready curve: real, imag, magnitude, phase_deg lists and the peak (largest magnitude) and the
    largest local ``peaks``."""
    v = np.asarray(values, dtype=complex).reshape(-1)
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    if v.size != f.size:
        raise InputError(f"curve {name!r}: {v.size} values for {f.size} frequencies")
    mag = np.abs(v)
    k = int(np.argmax(mag)) if mag.size else 0
    out = {"name": name, "quantity": quantity, "real": v.real.tolist(), "imag": v.imag.tolist(),
           "magnitude": mag.tolist(), "phase_deg": np.degrees(np.angle(v)).tolist(),
           "peak": {"frequency_hz": float(f[k]) if f.size else None,
                    "magnitude": float(mag[k]) if mag.size else None},
           "peaks": local_peaks(f, mag)}
    if unit:
        out["unit"] = unit
    return out


def output_curves(outputs: Sequence[Output], values: Sequence[np.ndarray], freqs_hz: np.ndarray) -> list[dict]:
    """One curve per output row: the output's name, or name[i] (1-based) for a multi-row OTM."""
    curves = []
    for o, y in zip(outputs, values):
        for i in range(y.shape[0]):
            nm = o.name if y.shape[0] == 1 else f"{o.name}[{i + 1}]"
            curves.append(curve(nm, o.quantity, freqs_hz, y[i], o.unit))
    return curves


def _pct(new: float | None, ref: float | None) -> float | None:
    if new is None or ref is None or ref == 0:
        return None
    return 100.0 * (new - ref) / ref


def comparison(cases: Sequence[tuple[str, Sequence[dict]]]) -> dict:
    """Per output (by curve name, in the first case's order): each case's peak and local peaks, the change of
    the peak frequency and magnitude in % relative to the first case (None where missing), and
    ``resonances``: every resonance of the first case matched to this case's nearest one (:func:`matched_peaks`)."""
    if not cases:
        return {"reference_case": None, "outputs": []}
    names: list[str] = []
    for _, curves in cases:
        for c in curves:
            if c["name"] not in names:
                names.append(c["name"])
    ref_name = cases[0][0]
    ref = {c["name"]: c for c in cases[0][1]}
    outputs = []
    for nm in names:
        rows = []
        quantity = None
        for case_name, curves in cases:
            c = next((c for c in curves if c["name"] == nm), None)
            if c is None:
                rows.append({"case": case_name, "peak": None, "peaks": [], "frequency_change_percent": None,
                             "magnitude_change_percent": None})
                continue
            quantity = quantity or c.get("quantity")
            r = ref.get(nm)
            rp = r["peak"] if r else {"frequency_hz": None, "magnitude": None}
            rows.append({"case": case_name, "peak": dict(c["peak"]), "peaks": list(c.get("peaks", [])),
                         "frequency_change_percent": _pct(c["peak"]["frequency_hz"], rp["frequency_hz"]),
                         "magnitude_change_percent": _pct(c["peak"]["magnitude"], rp["magnitude"]),
                         "resonances": matched_peaks(r.get("peaks", []) if r else [], c.get("peaks", []))})
        outputs.append({"name": nm, "quantity": quantity, "cases": rows})
    return {"reference_case": ref_name, "outputs": outputs}


def curves_csv(freqs_hz: np.ndarray, curves: Sequence[dict]) -> str:
    """CSV text: frequency_hz, then real, imag, magnitude and phase_deg columns per curve."""
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    for c in curves:
        if len(c["real"]) != f.size:
            raise InputError(f"curve {c['name']!r}: {len(c['real'])} values for {f.size} frequencies")
    buf = io.StringIO()
    head = ["frequency_hz"]
    for c in curves:
        nm = str(c["name"]).replace(",", "_").replace('"', "_")
        head += [f"{nm}.real", f"{nm}.imag", f"{nm}.magnitude", f"{nm}.phase_deg"]
    buf.write(",".join(head) + "\n")
    for i in range(f.size):
        row = [repr(float(f[i]))]
        for c in curves:
            row += [repr(float(c[k][i])) for k in ("real", "imag", "magnitude", "phase_deg")]
        buf.write(",".join(row) + "\n")
    return buf.getvalue()


_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _nice_ticks(lo: float, hi: float, n: int = 6) -> list[float]:
    if hi <= lo:
        return [lo]
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=10 * mag)
    first = math.ceil(lo / step - 1e-9) * step
    ticks, t = [], first
    while t <= hi + 1e-9 * step:
        ticks.append(round(t, 12))
        t += step
    return ticks


# the unit of each response quantity per unit force excitation, when the output names none
DEFAULT_UNITS = {"displacement": "m/N", "velocity": "(m/s)/N", "acceleration": "(m/s^2)/N", "force": "N/N"}


def response_label(quantity: str, unit: str = "") -> str:
    """The name and unit of an output's response, e.g. ``|acceleration| [(m/s^2)/N]``. An output that adds
    acceleration and displacement terms (an interface force recovered as M a + K x) is a force."""
    terms = set(quantity.split("+")) if quantity else set()
    name = "force" if {"acceleration", "displacement"} <= terms else (quantity or "response")
    unit = unit or DEFAULT_UNITS.get(name, "")
    return f"|{name}|" + (f" [{unit}]" if unit else "")


def plot_svg(output_name: str, series: Sequence[tuple[str, np.ndarray, np.ndarray]], *, unit: str = "",
             quantity: str = "", log_x: bool | None = None, width: int = 720, height: int = 420) -> str:
    """A self-contained SVG of |H(f)| for each (case_name, freqs_hz, magnitude): log magnitude axis (decade
    ticks), a frequency axis that is logarithmic when the band spans a decade or more (or as ``log_x`` says),
    the output's quantity and unit on the axis and in the title, and a legend below the plot with one row per
    case (it never clips a long name). No plotting library."""
    fs, ms = [], []
    for _, f, m in series:
        f = np.asarray(f, dtype=float)
        m = np.asarray(m, dtype=float)
        ok = np.isfinite(f) & np.isfinite(m) & (m > 0) & (f > 0)
        fs.append(f[ok])
        ms.append(m[ok])
    allf = np.concatenate(fs) if fs else np.zeros(0)
    allm = np.concatenate(ms) if ms else np.zeros(0)
    if allf.size == 0:
        f_lo, f_hi, d_lo, d_hi = (1.0, 10.0, -1, 1)
    else:
        f_lo, f_hi = float(allf.min()), float(allf.max())
        if f_hi <= f_lo:
            f_lo, f_hi = f_lo * 0.9, f_hi * 1.1
        d_lo = math.floor(math.log10(float(allm.min())))
        d_hi = math.ceil(math.log10(float(allm.max())))
        if d_hi <= d_lo:
            d_hi = d_lo + 1
    if log_x is None:
        log_x = f_hi / f_lo >= 10.0
    ml, mr, mt, mb = 78, 24, 40, 52
    legend_h = 18 * len(series) + 8
    height = max(height, mt + mb + 200 + legend_h)
    pw, ph = width - ml - mr, height - mt - mb - legend_h

    def fx(f):
        if log_x:
            return ml + pw * (np.log10(f) - math.log10(f_lo)) / (math.log10(f_hi) - math.log10(f_lo))
        return ml + pw * (f - f_lo) / (f_hi - f_lo)

    def my(m):
        return mt + ph * (1.0 - (np.log10(m) - d_lo) / (d_hi - d_lo))

    esc = html.escape
    ylabel = response_label(quantity, unit)
    title = f"{output_name}: {ylabel} per unit excitation"
    p = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
         f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">',
         f'<rect width="{width}" height="{height}" fill="white"/>',
         f'<text x="{ml + pw / 2:.1f}" y="22" text-anchor="middle" font-size="14">{esc(title)}</text>']
    for d in range(d_lo, d_hi + 1):
        y = my(10.0 ** d)
        p.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + pw}" y2="{y:.1f}" stroke="#ddd"/>')
        p.append(f'<text x="{ml - 6}" y="{y + 4:.1f}" text-anchor="end">1e{d}</text>')
    xt = _log_ticks(f_lo, f_hi) if log_x else _nice_ticks(f_lo, f_hi)
    for t in xt:
        x = fx(t)
        p.append(f'<line x1="{x:.1f}" y1="{mt}" x2="{x:.1f}" y2="{mt + ph}" stroke="#eee"/>')
        p.append(f'<text x="{x:.1f}" y="{mt + ph + 16}" text-anchor="middle">{t:g}</text>')
    p.append(f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="black"/>')
    p.append(f'<text x="{ml + pw / 2:.1f}" y="{mt + ph + 36}" text-anchor="middle">frequency [Hz]'
             f'{" (log)" if log_x else ""}</text>')
    p.append(f'<text x="18" y="{mt + ph / 2:.1f}" text-anchor="middle" '
             f'transform="rotate(-90 18 {mt + ph / 2:.1f})">{esc(ylabel)}</text>')
    for k, ((case, _, _), f, m) in enumerate(zip(series, fs, ms)):
        col = _COLOURS[k % len(_COLOURS)]
        if f.size:
            pts = " ".join(f"{x:.2f},{y:.2f}" for x, y in zip(fx(f), my(m)))
            p.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1.5"/>')
        ly = mt + ph + mb + 4 + 18 * k
        p.append(f'<line x1="{ml}" y1="{ly}" x2="{ml + 24}" y2="{ly}" stroke="{col}" stroke-width="2"/>')
        p.append(f'<text x="{ml + 30}" y="{ly + 4}">{esc(str(case))}</text>')
    p.append("</svg>")
    return "\n".join(p)


def _log_ticks(lo: float, hi: float) -> list[float]:
    """1, 2, 5 times the powers of ten within [lo, hi] (just the powers when the band spans many decades)."""
    steps = (1, 2, 5) if math.log10(hi / lo) < 3 else (1,)
    return [m * 10.0 ** k for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
            for m in steps if lo <= m * 10.0 ** k <= hi]


def frf_block(freqs_hz: np.ndarray, curves: Sequence[dict], info: dict) -> dict:
    """The case result's ``frf`` block: frequency_hz, outputs (curves), method, modes and residual vectors
    used, plus the solver info."""
    return {"frequency_hz": np.asarray(freqs_hz, dtype=float).tolist(), "outputs": list(curves),
            "method": info.get("method"), "modes_used": info.get("modes_used"),
            "residual_vectors_used": info.get("residual_vectors_used", 0),
            "solver": {k: v for k, v in info.items()
                       if k not in ("method", "modes_used", "residual_vectors_used")}}
