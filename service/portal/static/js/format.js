// Number, size and time formats of the portal's tables.

export const COMPONENT_NAMES = { 1: 'x', 2: 'y', 3: 'z', 4: 'rx', 5: 'ry', 6: 'rz' };

/** "y (2)": a DOF component by its axis and number. */
export function component(c) {
  const name = COMPONENT_NAMES[c];
  return name ? `${name} (${c})` : String(c);
}

/** A number with `digits` significant digits; exponent form for very small or large magnitudes. */
export function num(x, digits = 5) {
  if (x === null || x === undefined) return '—';
  if (typeof x !== 'number') return String(x);
  if (!Number.isFinite(x)) return String(x);
  if (x === 0) return '0';
  const a = Math.abs(x);
  if (a < 1e-3 || a >= 1e7) return x.toExponential(digits - 1).replace(/\.?0+e/, 'e');
  return String(Number(x.toPrecision(digits)));
}

/** A frequency in Hz: two decimals (the README's tables), exponent form below 0.005 Hz. */
export function hz(x) {
  if (x === null || x === undefined) return '—';
  if (Math.abs(x) < 0.005 && x !== 0) return x.toExponential(2);
  return x.toFixed(2);
}

export function percent(x, digits = 1) {
  if (x === null || x === undefined || !Number.isFinite(x)) return '—';
  return `${x >= 0 ? '+' : ''}${x.toFixed(digits)} %`;
}

export function bytes(n) {
  if (n === null || n === undefined) return '—';
  const units = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
  let i = 0;
  let v = n;
  while (v >= 1024 && i < units.length - 1) { v /= 1024; i += 1; }
  return `${i ? v.toFixed(1) : v} ${units[i]}`;
}

export function when(iso) {
  if (!iso) return '—';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString(undefined, { dateStyle: 'short', timeStyle: 'medium' });
}

/** Seconds between two ISO times (to now when `b` is missing), as "1.2 s" or "3 min 4 s". */
export function duration(a, b) {
  if (!a) return '—';
  const s = ((b ? new Date(b) : new Date()) - new Date(a)) / 1000;
  if (!Number.isFinite(s) || s < 0) return '—';
  if (s < 60) return `${s.toFixed(1)} s`;
  const m = Math.floor(s / 60);
  return m < 60 ? `${m} min ${Math.round(s % 60)} s` : `${Math.floor(m / 60)} h ${m % 60} min`;
}

/** "22 × 22" */
export function shape(s) {
  return Array.isArray(s) ? s.join(' × ') : '—';
}

/** A JSON value on one line with a space after each comma ([[1, 2], [11, 2]]). */
export function compactJson(v) {
  if (Array.isArray(v)) return `[${v.map(compactJson).join(', ')}]`;
  if (v && typeof v === 'object') {
    return `{${Object.entries(v).map(([k, x]) => `${JSON.stringify(k)}: ${compactJson(x)}`).join(', ')}}`;
  }
  return JSON.stringify(v);
}
