"""Frequency grids in Hz: ranges, explicit values, points clustered about the natural frequencies, and the
split of a grid into chunks solved separately; the input checks of a number that the other modules share.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import InputError

TWO_PI = 2.0 * np.pi
DEFAULT_MAX_POINTS = 10_000


def _finite_number(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{what}: expected a finite number, got {value!r}")
    return v


def _unique_sorted(f: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    f = np.unique(f)
    if f.size < 2:
        return f
    keep = np.concatenate([[True], np.diff(f) > rtol * np.maximum(np.abs(f[1:]), 1e-300)])
    return f[keep]


def cluster_points(natural_hz: Sequence[float], lo: float, hi: float, *, points_per_mode: int = 7,
                   damping: float = 0.01, spread: float = 3.0) -> np.ndarray:
    """Points clustered about each natural frequency f_n in [lo, hi] (Nastran FREQ3/FREQ4 idea).

    The half-power band of a mode with damping zeta is f_n (1 +- zeta), width 2 zeta f_n. The points are
    f_n (1 + zeta s) for s evenly spaced over [-spread, spread] with ``points_per_mode`` points across the
    half-power band s in [-1, 1] (f_n itself included), i.e. a step of 2 zeta f_n / (points_per_mode - 1).
    With the defaults (zeta = 1 %, 7 points) the peak of a 1 % damped mode is resolved to better than 1 %.
    """
    ppm = int(points_per_mode)
    step = 2.0 / max(ppm - 1, 1)
    n_side = int(math.ceil(spread / step - 1e-12))
    s = step * np.arange(-n_side, n_side + 1)
    fn = np.asarray(natural_hz, dtype=float).reshape(-1)
    fn = fn[np.isfinite(fn) & (fn > 0) & (fn >= lo) & (fn <= hi)]
    if fn.size == 0:
        return np.zeros(0)
    pts = (fn[:, None] * (1.0 + damping * s[None, :])).reshape(-1)
    return pts[(pts >= lo) & (pts <= hi)]


def frequency_grid(start: float | None = None, stop: float | None = None, count: int | None = None,
                   spacing: str = "linear", values: Sequence[float] | None = None,
                   clustered_about: Sequence[float] | None = None, points_per_mode: int = 7,
                   damping: float = 0.01, spread: float = 3.0, max_points: int = DEFAULT_MAX_POINTS,
                   what: str = "frf.frequencies") -> np.ndarray:
    """Sorted, unique frequency grid in Hz: the union of a range, explicit values and clustered points.

    - range: ``start``, ``stop`` (stop > start) and ``count`` points, ``spacing`` "linear" (linspace) or
      "log" (geomspace, start > 0);
    - ``values``: an explicit list (each >= 0);
    - ``clustered_about``: natural frequencies in Hz; each one inside the band (``start``..``stop``, or the
      span of ``values``) gets :func:`cluster_points` for a ``damping`` (zeta) half-power band. With a band
      and no ``count``, ``points_per_mode`` log-spaced points also fill each gap between the band ends and
      the modes.

    Errors (:class:`InputError`, naming the field): no points, stop <= start, a non-positive start with log
    spacing, negative or non-finite values, more than ``max_points`` points.
    """
    if spacing not in ("linear", "log"):
        raise InputError(f"{what}.spacing: expected 'linear' or 'log', got {spacing!r}")
    max_points = int(max_points)
    parts: list[np.ndarray] = []
    band: tuple[float, float] | None = None
    if start is not None or stop is not None or count is not None:
        if start is None or stop is None:
            raise InputError(f"{what}: a range needs both start and stop (got start={start}, stop={stop})")
        lo = _finite_number(start, f"{what}.start")
        hi = _finite_number(stop, f"{what}.stop")
        if lo < 0:
            raise InputError(f"{what}.start: frequencies must be >= 0 Hz, got {lo}")
        if hi <= lo:
            raise InputError(f"{what}.stop: must be greater than start ({lo} Hz), got {hi}")
        if spacing == "log" and lo <= 0:
            raise InputError(f"{what}.start: log spacing needs a positive start, got {lo}")
        band = (lo, hi)
        if count is None:
            if clustered_about is None:
                raise InputError(f"{what}.count: the number of points of the range is missing")
        else:
            try:
                n = int(count)
            except (TypeError, ValueError):
                raise InputError(f"{what}.count: expected an integer, got {count!r}") from None
            if n != count or n < 2:
                raise InputError(f"{what}.count: expected an integer >= 2, got {count!r}")
            if n > max_points:
                raise InputError(f"{what}.count: {n} points is more than the limit of {max_points}")
            parts.append(np.linspace(lo, hi, n) if spacing == "linear" else np.geomspace(lo, hi, n))
    if values is not None:
        v = np.asarray(values, dtype=float).reshape(-1) if len(values) else np.zeros(0)
        if v.size == 0:
            raise InputError(f"{what}.values: the list of frequencies is empty")
        if v.size > max_points:
            raise InputError(f"{what}.values: {v.size} points is more than the limit of {max_points}")
        if not np.all(np.isfinite(v)):
            raise InputError(f"{what}.values: every frequency must be finite")
        if np.any(v < 0):
            raise InputError(f"{what}.values: frequencies must be >= 0 Hz, got {float(v.min())}")
        parts.append(v)
        if band is None:
            band = (float(v.min()), float(v.max()))
    if clustered_about is not None:
        zeta = _finite_number(damping, f"{what}.damping")
        if zeta <= 0 or zeta >= 1:
            raise InputError(f"{what}.damping: the clustering damping ratio must be in (0, 1), got {zeta}")
        if int(points_per_mode) < 1:
            raise InputError(f"{what}.points_per_mode: expected at least 1, got {points_per_mode}")
        if not spread > 0:
            raise InputError(f"{what}.spread: expected a positive number of half-power bandwidths, got {spread}")
        if band is None:
            raise InputError(f"{what}: clustering needs a band (start and stop, or values)")
        fn = np.asarray(clustered_about, dtype=float).reshape(-1)
        parts.append(cluster_points(fn, *band, points_per_mode=points_per_mode, damping=zeta,
                                    spread=spread))
        if count is None and start is not None:
            inside = np.sort(fn[np.isfinite(fn) & (fn > band[0]) & (fn < band[1])])
            anchors = np.concatenate([[band[0]], inside, [band[1]]])
            for a, b in zip(anchors[:-1], anchors[1:]):
                if a > 0:
                    parts.append(np.geomspace(a, b, int(points_per_mode) + 2))
                else:
                    parts.append(np.linspace(a, b, int(points_per_mode) + 2))
    if not parts:
        raise InputError(f"{what}: the frequency grid is empty; give start, stop and count, or values")
    total = sum(p.size for p in parts)
    grid = _unique_sorted(np.concatenate(parts)) if total else np.zeros(0)
    if grid.size == 0:
        raise InputError(f"{what}: the frequency grid is empty")
    if grid.size > max_points:
        raise InputError(f"{what}: {grid.size} frequency points is more than the limit of {max_points}")
    return grid


def frequency_chunks(freqs_hz: np.ndarray, n_chunks: int) -> list[np.ndarray]:
    """Split a grid into at most ``n_chunks`` contiguous, non-empty chunks (np.array_split). Solving each
    chunk separately and concatenating along the frequency axis gives the single-run result exactly."""
    n = int(n_chunks)
    if n < 1:
        raise InputError(f"frf.chunks: expected at least 1 chunk, got {n_chunks}")
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    return [c for c in np.array_split(f, min(n, max(f.size, 1))) if c.size]
