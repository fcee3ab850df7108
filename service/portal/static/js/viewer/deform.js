// The numbers behind the drawing, on plain typed arrays (no three.js, no DOM): the model's extent, a mode's
// largest translation, each point's displacement magnitude, and the deformed positions written in place.
// Only the translations (components 1-3) move a grid; rotations are not drawn.

/** Centre, radius (half the diagonal) and extent [dx, dy, dz] of flat xyz arrays taken together. */
export function bounds(...arrays) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const xyz of arrays) {
    for (let i = 0; i < xyz.length; i += 3) {
      for (let k = 0; k < 3; k += 1) {
        lo[k] = Math.min(lo[k], xyz[i + k]);
        hi[k] = Math.max(hi[k], xyz[i + k]);
      }
    }
  }
  if (lo[0] === Infinity) return { center: [0, 0, 0], radius: 1, extent: [0, 0, 0] };
  const extent = hi.map((v, k) => v - lo[k]);
  const radius = Math.hypot(...extent) / 2 || 1;
  return { center: hi.map((v, k) => (v + lo[k]) / 2), radius, extent };
}

/** |translation| of every grid of one mode (`values`: the mode's view, `nc` components a grid, `t` where
 * components 1-3 sit or -1), written into `out`; a missing or NaN component counts as zero. */
export function magnitudes(out, values, nc, t) {
  for (let i = 0, n = out.length; i < n; i += 1) {
    let s = 0;
    for (let k = 0; k < 3; k += 1) {
      const v = t[k] < 0 ? 0 : values[i * nc + t[k]];
      if (v === v) s += v * v;            // NaN: the grid lacks the component
    }
    out[i] = Math.sqrt(s);
  }
  return out;
}

/** The largest of |translation| over the grids and |height| over the free surface (1 if all are zero). */
export function largest(gridMagnitudes, heights) {
  let m = 0;
  for (const v of gridMagnitudes) m = Math.max(m, v);
  for (const v of heights) m = Math.max(m, Math.abs(v));
  return m || 1;
}

/** positions = base + factor * translation, in place (`out` and `base`: 3 floats a grid). */
export function deform(out, base, values, nc, t, factor) {
  const n = base.length / 3;
  for (let i = 0; i < n; i += 1) {
    const row = i * nc;
    for (let k = 0; k < 3; k += 1) {
      const v = t[k] < 0 ? 0 : values[row + t[k]];
      out[3 * i + k] = base[3 * i + k] + (v === v ? factor * v : 0);
    }
  }
  return out;
}

/** Free-surface points: base moved vertically by factor * height, in place. */
export function lift(out, base, heights, factor) {
  for (let i = 0, n = heights.length; i < n; i += 1) {
    out[3 * i] = base[3 * i];
    out[3 * i + 1] = base[3 * i + 1];
    out[3 * i + 2] = base[3 * i + 2] + factor * heights[i];
  }
  return out;
}
