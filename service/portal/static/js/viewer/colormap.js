// The colour scale of displacement magnitude: dark blue (at rest) through teal and yellow to red (the
// mode's largest). The same stops draw the legend (portal.css, .colour-scale).

export const STOPS = [
  [0.00, [0x30, 0x12, 0x3b]],
  [0.20, [0x28, 0x6b, 0xd5]],
  [0.40, [0x1a, 0xc7, 0xc2]],
  [0.60, [0x8b, 0xe5, 0x4b]],
  [0.80, [0xf5, 0xb3, 0x24]],
  [1.00, [0xc4, 0x24, 0x0e]],
];

/** sRGB (0-1) of t in [0, 1], written into out[at..at+2]. */
export function colourAt(t, out, at = 0) {
  const x = Math.min(1, Math.max(0, t === t ? t : 0));
  let i = 1;
  while (i < STOPS.length - 1 && STOPS[i][0] < x) i += 1;
  const [x0, c0] = STOPS[i - 1];
  const [x1, c1] = STOPS[i];
  const w = (x - x0) / (x1 - x0);
  for (let k = 0; k < 3; k += 1) out[at + k] = (c0[k] + w * (c1[k] - c0[k])) / 255;
  return out;
}

/** Colours (3 floats a point) for magnitudes relative to `max`; `convert` maps an sRGB triple in place to
 * the renderer's working colour space. */
export function paint(out, magnitudes, max, convert) {
  for (let i = 0, n = magnitudes.length; i < n; i += 1) {
    colourAt(Math.abs(magnitudes[i]) / max, out, 3 * i);
    if (convert) convert(out, 3 * i);
  }
  return out;
}
