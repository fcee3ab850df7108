// Frequency-response curves: one interactive plot per output with every case (uPlot): log or linear
// axes, magnitude / phase / real / imaginary part, cases toggled, zoom by dragging or by typed limits;
// the peak and resonance comparison; the CSV and SVG downloads. Drawn from the result JSON alone.

import uPlot from '../vendor/uplot/uPlot.esm.js';
import { download, jobPath } from './api.js';
import { h, newId, note, scrollTable } from './dom.js';
import { hz, num, percent } from './format.js';

// Okabe-Ito: told apart with the common colour-vision deficiencies; dashes tell cases apart in grey too
const COLOURS = ['#0072B2', '#D55E00', '#009E73', '#CC79A7', '#E69F00', '#56B4E9', '#000000', '#F0E442'];
const DASHES = [[], [8, 4], [2, 3], [10, 3, 2, 3]];
const QUANTITIES = { magnitude: 'magnitude', phase_deg: 'phase (deg)', real: 'real part', imag: 'imaginary part' };

/** The curves of one output across the cases: [{case, f, curve}]. */
export function outputsOf(result) {
  const by = new Map();
  for (const c of result.cases || []) {
    for (const curve of c.frf?.outputs || []) {
      if (!by.has(curve.name)) by.set(curve.name, []);
      by.get(curve.name).push({ case: c.name, f: c.frf.frequency_hz, curve });
    }
  }
  return by;
}

/** Each case's curve on the union of the frequency grids (clustered grids differ between cases). */
function aligned(series, quantity, logX) {
  const tables = series.map((s) => {
    const keep = s.f.map((f, i) => i).filter((i) => !logX || s.f[i] > 0);
    return [keep.map((i) => s.f[i]), keep.map((i) => s.curve[quantity][i])];
  });
  return uPlot.join(tables);
}

function plotOptions(state, series, width, onZoom, onCursor) {
  const { quantity, logX, logY } = state;
  const unit = series[0].curve.unit;
  return {
    width,
    height: Math.max(240, Math.min(420, Math.round(width * 0.5))),
    legend: { show: false },
    cursor: { drag: { x: true, y: false }, points: { size: 6 } },
    // x: the data's own extent (a log axis would round out to whole decades), and exactly a zoom's limits
    scales: { x: { time: false, distr: logX ? 3 : 1, range: (u, min, max) => [min, max] }, y: { distr: logY ? 3 : 1 } },
    axes: [
      { label: 'frequency (Hz)', stroke: '#333', grid: { stroke: '#e6e6e6' } },
      { label: `${QUANTITIES[quantity]}${unit && quantity !== 'phase_deg' ? ` (${unit})` : ''}`, stroke: '#333',
        grid: { stroke: '#e6e6e6' }, size: 70, values: (u, ticks) => ticks.map((t) => num(t, 3)) },
    ],
    series: [{ label: 'frequency (Hz)' }, ...series.map((s, i) => ({
      label: s.case, stroke: COLOURS[i % COLOURS.length], dash: DASHES[Math.floor(i / COLOURS.length) % DASHES.length] || [],
      width: 1.6, spanGaps: true, show: state.shown[i], points: { show: false },
    }))],
    hooks: { setScale: [(u, key) => { if (key === 'x') onZoom(u.scales.x.min, u.scales.x.max); }],
      setCursor: [(u) => onCursor(u)] },
  };
}

function comparisonTable(cmp) {
  if (!cmp) return null;
  const rows = [];
  for (const c of cmp.cases) {
    const res = c.resonances || [];
    const first = [h('th', { scope: 'row', rowspan: String(Math.max(1, res.length)), text: c.case }),
      h('td', { rowspan: String(Math.max(1, res.length)), class: 'num', text: `${hz(c.peak.frequency_hz)} Hz, ${num(c.peak.magnitude, 4)}` })];
    if (!res.length) rows.push(h('tr', {}, first, h('td', { colspan: '4', class: 'muted', text: 'no resonance matched' })));
    res.forEach((r, i) => rows.push(h('tr', {}, i === 0 ? first : null,
      h('td', { class: 'num', text: `${hz(r.reference_hz)} → ${hz(r.frequency_hz)}` }),
      h('td', { class: 'num', text: percent(r.frequency_change_percent) }),
      h('td', { class: 'num', text: `${num(r.reference_magnitude, 4)} → ${num(r.magnitude, 4)}` }),
      h('td', { class: 'num', text: percent(r.magnitude_change_percent) }))));
  }
  return h('table', { class: 'data comparison' },
    h('caption', { text: `Peaks, and the resonances of “${cmp.reference_case || cmp.cases[0]?.case}” matched to each case's` }),
    h('thead', {}, h('tr', {}, ['Case', 'Peak', 'Resonance (Hz)', 'Δf', 'Magnitude', 'Δ magnitude']
      .map((t) => h('th', { scope: 'col', text: t })))),
    h('tbody', {}, rows));
}

/** One output's section: plot, controls, comparison table, downloads. */
export function frfSection(jobId, name, series, comparison) {
  const state = { quantity: 'magnitude', logX: false, logY: true, shown: series.map(() => true), zoom: null };
  const id = newId('frf');
  const plotBox = h('div', { class: 'plot', id: `${id}-plot`, dataset: { output: name } });
  const readout = h('output', { class: 'readout small', id: `${id}-readout` });
  const errors = h('div', { 'aria-live': 'polite' });
  const from = h('input', { type: 'text', inputmode: 'decimal', id: `${id}-from`, size: '8' });
  const to = h('input', { type: 'text', inputmode: 'decimal', id: `${id}-to`, size: '8' });
  let plot = null;

  function visible() {
    plotBox.dataset.visible = series.filter((_, i) => state.shown[i]).map((s) => s.case).join('|');
  }

  function onZoom(min, max) {
    from.value = num(min, 6);
    to.value = num(max, 6);
  }

  function onCursor(u) {
    const i = u.cursor.idx;
    if (i === null || i === undefined) { readout.value = ''; return; }
    const parts = series.map((s, j) => (state.shown[j] && u.data[j + 1][i] !== null && u.data[j + 1][i] !== undefined
      ? `${s.case} ${num(u.data[j + 1][i], 4)}` : null)).filter(Boolean);
    readout.value = `${hz(u.data[0][i])} Hz: ${parts.join(' · ')}`;
  }

  function draw() {
    const keep = plot ? { min: plot.scales.x.min, max: plot.scales.x.max } : null;
    plot?.destroy();
    const width = Math.max(280, plotBox.clientWidth || 640);
    plot = new uPlot(plotOptions(state, series, width, onZoom, onCursor), aligned(series, state.quantity, state.logX), plotBox);
    if (state.zoom || keep) {
      const z = state.zoom || keep;
      if (!state.logX || z.min > 0) plot.setScale('x', z);
    }
    visible();
  }

  const quantity = h('select', { id: `${id}-q` }, Object.entries(QUANTITIES).map(([k, t]) => h('option', { value: k, text: t })));
  const logX = h('input', { type: 'checkbox', id: `${id}-logx` });
  const logY = h('input', { type: 'checkbox', id: `${id}-logy`, checked: true });
  quantity.addEventListener('change', () => {
    state.quantity = quantity.value;
    logY.disabled = state.quantity !== 'magnitude';           // phase and parts change sign: linear only
    state.logY = !logY.disabled && logY.checked;
    draw();
  });
  logX.addEventListener('change', () => { state.logX = logX.checked; state.zoom = null; plot?.destroy(); plot = null; draw(); });
  logY.addEventListener('change', () => { state.logY = logY.checked; draw(); });

  const toggles = series.map((s, i) => {
    const box = h('input', { type: 'checkbox', id: `${id}-case-${i}`, checked: true, dataset: { case: s.case } });
    box.addEventListener('change', () => {
      state.shown[i] = box.checked;
      plot.setSeries(i + 1, { show: box.checked });
      visible();
    });
    return h('label', { class: 'check case-toggle', for: box.id }, box,
      h('span', { class: 'swatch', dataset: { colour: String(i % COLOURS.length) } }), ` ${s.case}`);
  });

  function applyZoom(e) {
    e.preventDefault();
    const min = Number(from.value);
    const max = Number(to.value);
    if (!Number.isFinite(min) || !Number.isFinite(max) || min >= max || (state.logX && min <= 0)) {
      errors.replaceChildren(note('error', 'Give a lower and a higher frequency in Hz (above 0 on a log axis).'));
      return;
    }
    errors.replaceChildren();
    state.zoom = { min, max };
    plot.setScale('x', state.zoom);
  }
  function resetZoom() {
    state.zoom = null;
    const xs = plot.data[0];
    plot.setScale('x', { min: xs[0], max: xs[xs.length - 1] });
  }

  const caseNames = series.map((s) => s.case);
  const downloads = h('div', { class: 'downloads' },
    h('span', { class: 'small', text: 'Download: ' }),
    h('button', { type: 'button', class: 'small', text: 'SVG (all cases)', onclick: () => fetchFile(jobPath(jobId, `/frf/${encodeURIComponent(name)}.svg`), `${jobId}_${name}.svg`) }),
    caseNames.map((c) => h('button', { type: 'button', class: 'small', dataset: { csv: c }, text: `CSV: ${c}`,
      onclick: () => fetchFile(jobPath(jobId, `/frf/${encodeURIComponent(name)}.csv?case=${encodeURIComponent(c)}`), `${jobId}_${c}_${name}.csv`) })));
  function fetchFile(path, fallback) {
    download(path, fallback).catch((e) => errors.replaceChildren(note('error', e.message)));
  }

  const unit = series[0].curve.unit ? ` (${series[0].curve.unit})` : '';
  const section = h('section', { class: 'frf', 'aria-labelledby': `${id}-title`, dataset: { output: name } },
    h('h3', { id: `${id}-title`, text: `FRF ${name}: ${series[0].curve.quantity || ''}${unit}` }),
    h('div', { class: 'plot-controls' },
      h('fieldset', {}, h('legend', { text: 'Cases' }), toggles),
      h('fieldset', {}, h('legend', { text: 'Axes' }),
        h('label', { for: quantity.id, text: 'show ' }), quantity,
        h('label', { class: 'check', for: logX.id }, logX, ' log frequency'),
        h('label', { class: 'check', for: logY.id }, logY, ' log magnitude')),
      h('form', { class: 'zoom', onsubmit: applyZoom, 'aria-label': 'frequency range' },
        h('fieldset', {}, h('legend', { text: 'Zoom (or drag across the plot)' }),
          h('label', { for: from.id, text: 'from ' }), from, h('label', { for: to.id, text: ' to ' }), to, ' Hz ',
          h('button', { type: 'submit', class: 'small', text: 'Zoom' }),
          h('button', { type: 'button', class: 'small', text: 'Reset', onclick: resetZoom })))),
    plotBox, readout, errors, downloads,
    scrollTable(comparisonTable(comparison), `comparison ${name}`));

  // drawn once the section has a width (a hidden tab has none), again when it changes
  let lastWidth = 0;
  const observer = new ResizeObserver(() => {
    const w = plotBox.clientWidth;
    if (!w || Math.abs(w - lastWidth) < 8) return;
    lastWidth = w;
    if (!plot) draw();
    else plot.setSize({ width: w, height: Math.max(240, Math.min(420, Math.round(w * 0.5))) });
  });
  observer.observe(plotBox);
  section.close = () => { observer.disconnect(); plot?.destroy(); };
  return section;
}
