// The mode-shape viewer of a job's page: one or two views side by side (two modes, or one mode in two cases:
// uncontrolled vs controlled), each with its case and mode; shared play/pause, scale and camera. One
// animation loop drives every view; paused, a view draws only when something changes. Each case's
// download is fetched once, whichever view shows it.

import { h, note } from '../dom.js';
import { colourScale } from './legend.js';
import { viewPanel } from './panel.js';
import { ModeView, webglAvailable } from './view.js';

const PERIOD = 1.6;            // seconds per cycle of the animation, whatever the mode's frequency

/** Build the viewer in `root`. cases: the result's cases with shapes; erdPoint: where the axes go;
 * load(url): a ModeShapes promise (shapesLoader). Returns {close}. */
export function createViewer(root, { cases, erdPoint, load }) {
  if (!webglAvailable()) {
    root.replaceChildren(note('error', 'This browser cannot draw WebGL, which the 3D viewer needs; the mode '
      + 'shapes can still be downloaded (GET /v1/jobs/{id}/shapes?case=NAME).'));
    return { close() {} };
  }
  const still = window.matchMedia?.('(prefers-reduced-motion: reduce)').matches;
  let playing = false;
  let phase = Math.PI / 2;       // full deflection when paused before it ever played
  let last = null;
  let request = 0;             // the pending animation frame

  const play = h('button', { type: 'button', id: 'shapes-play', 'aria-pressed': 'false', text: 'Play' });
  const scale = h('input', { type: 'range', id: 'shapes-scale', min: '0', max: '5', step: '0.1', value: '1' });
  const scaleText = h('output', { for: 'shapes-scale', id: 'shapes-scale-value', text: '×1.0' });
  const two = h('input', { type: 'checkbox', id: 'shapes-two', checked: cases.length > 1 });
  const link = h('input', { type: 'checkbox', id: 'shapes-link', checked: true });
  const reset = h('button', { type: 'button', id: 'shapes-reset', text: 'Reset view' });
  const grid = h('div', { class: 'mode-views' });
  const views = [];
  root.replaceChildren(
    h('div', { class: 'mode-toolbar' }, play,
      h('label', { for: 'shapes-scale', text: 'Scale' }), scale, scaleText,
      h('span', { class: 'check' }, two, h('label', { for: 'shapes-two', text: 'Two views side by side' })),
      h('span', { class: 'check' }, link, h('label', { for: 'shapes-link', text: 'Same camera in both' })),
      reset),
    grid, colourScale());

  const amplitude = () => Number(scale.value) * Math.sin(phase);
  const shown = () => views.filter((v) => !v.panel.el.hidden && v.view);

  function drawAll(animating = false) {
    const a = amplitude();
    shown().forEach((v) => v.view.draw(a, animating));
  }

  function tick(now) {
    if (last !== null) phase = (phase + ((now - last) / 1000) * ((2 * Math.PI) / PERIOD)) % (2 * Math.PI);
    last = now;
    drawAll(true);
    request = requestAnimationFrame(tick);
  }

  function setPlaying(on) {
    playing = on;
    play.textContent = on ? 'Pause' : 'Play';
    play.setAttribute('aria-pressed', String(on));
    cancelAnimationFrame(request);
    last = null;
    if (on) request = requestAnimationFrame(tick);
    else drawAll();
  }

  function cameraMoved(from) {
    if (!link.checked) return;
    shown().filter((v) => v.view !== from).forEach((v) => v.view.follow(from));
  }

  function showMode(v, k) {
    const s = v.shapes;
    v.mode = k;
    v.view.setMode(k);
    v.view.setLabel(`3D view: ${s.caseName}, mode ${s.modes[k].mode}`);
    v.view.draw(amplitude());
    v.panel.showInfo(s, k);
    Object.assign(v.panel.el.dataset, { case: s.caseName, mode: String(k), state: 'ready' });
  }

  async function showCase(v, name, k) {
    const token = (v.token = (v.token || 0) + 1);
    v.panel.el.dataset.state = 'loading';
    v.panel.modeSelect.disabled = true;
    try {
      const s = await load(cases.find((c) => c.name === name).shapes.download);
      if (token !== v.token) return;          // another case was picked meanwhile
      v.shapes = s;
      v.view.setShapes(s);
      const other = shown().find((w) => w !== v && w.shapes);
      if (link.checked && other) v.view.follow(other.view);
      const mode = Math.min(k, s.nModes - 1);
      v.panel.setModes(s, mode);
      showMode(v, mode);
    } catch (e) {
      if (token !== v.token) return;
      v.panel.el.dataset.state = 'error';
      v.panel.showError(`The mode shapes of ${name} did not load: ${e.message}`);
    }
  }

  function makeView(index, caseName, k) {
    const panel = viewPanel(index, cases);
    grid.append(panel.el);
    const v = { panel, view: null, shapes: null };
    try {
      v.view = new ModeView(panel.stage, { label: `3D view ${index + 1}`, erdPoint, onCamera: cameraMoved });
    } catch (e) {
      panel.showError(`The 3D view could not start: ${e.message}`);
      return v;
    }
    panel.caseSelect.value = caseName;
    panel.caseSelect.addEventListener('change', () => showCase(v, panel.caseSelect.value, v.mode || 0));
    panel.modeSelect.addEventListener('change', () => showMode(v, Number(panel.modeSelect.value)));
    showCase(v, caseName, k);
    return v;
  }

  // two views: the second shows the next case at the same mode (uncontrolled beside controlled), or, with
  // one case, the next mode
  views.push(makeView(0, cases[0].name, 0),
    makeView(1, cases[Math.min(1, cases.length - 1)].name, cases.length > 1 ? 0 : 1));

  function layout() {
    views[1].panel.el.hidden = !two.checked;
    grid.classList.toggle('two', two.checked);
    link.disabled = !two.checked;
    drawAll();
  }

  play.addEventListener('click', () => setPlaying(!playing));
  scale.addEventListener('input', () => {
    scaleText.textContent = `×${Number(scale.value).toFixed(1)}`;
    if (!playing) drawAll();
  });
  two.addEventListener('change', layout);
  link.addEventListener('change', () => { if (link.checked && views[0].view) cameraMoved(views[0].view); });
  reset.addEventListener('click', () => shown().forEach((v) => v.shapes && v.view.fit()));
  layout();
  setPlaying(!still);

  return {
    close() {
      cancelAnimationFrame(request);
      views.forEach((v) => v.view?.dispose());
    },
  };
}
