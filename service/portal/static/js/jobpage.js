// A job's page (/jobs/{id}): status and progress, live from the job's event stream; when it succeeded,
// its result: downloads, per case the eigen, control, residual and solver blocks, the mode shapes in 3D,
// the FRF plots.

import { api, download, jobPath } from './api.js';
import { clear, h, note, scrollTable } from './dom.js';
import { ACTIVE, followJob } from './events.js';
import { duration, when } from './format.js';
import { frfSection, outputsOf } from './frf.js';
import { modeShapesSection } from './modeshapes.js';
import {
  caseSummary, controlBlock, eigenTable, erdBlock, kv, liquidBlock, otherFields, provenanceBlock,
  residualBlock, rigidBodyMass, solverBlock,
} from './result.js';
import { badge, progress } from './status.js';
import { tabs } from './tabs.js';

const SHOWN = new Set(['name', 'type', 'erd', 'rigid_body_mass', 'cases', 'comparison', 'provenance', 'liquid',
  'matrices', 'substructure_spec']);

function statusBlock(job, onCancel) {
  return h('div', { class: 'status-block' },
    h('div', { class: 'status-line' }, badge(job.status), progress(job),
      ACTIVE.has(job.status) ? h('button', { type: 'button', id: 'cancel-job', text: 'Cancel job', onclick: onCancel }) : null),
    kv([['submitted', when(job.created_at)], ['started', job.started_at ? when(job.started_at) : null],
      ['finished', job.finished_at ? when(job.finished_at) : null],
      ['run time', job.started_at ? duration(job.started_at, job.finished_at) : null], ['attempts', job.attempts]], 'times'),
    job.error ? note('error', `${job.error.code}: ${job.error.message}`) : null);
}

function casePanel(c, components) {
  return h('div', { class: 'case', dataset: { case: c.name } },
    caseSummary(c),
    h('h3', { text: 'Modes' }), scrollTable(eigenTable(c), `eigen table ${c.name}`),
    h('h3', { text: 'Control' }), scrollTable(controlBlock(c.control, components), `control ${c.name}`),
    c.residual ? [h('h3', { text: 'Rigid-body residual' }), scrollTable(residualBlock(c.residual, components), `residual ${c.name}`)] : null,
    h('h3', { text: 'Solver' }), scrollTable(solverBlock(c.solver), `solver ${c.name}`));
}

export function renderResult(el, result, jobId) {
  const components = result.erd?.components;
  const frf = outputsOf(result);
  const shapes = modeShapesSection(result);
  const sections = shapes ? [shapes] : [];
  clear(el,
    h('div', { class: 'downloads', id: 'downloads' }, h('span', { text: 'Download: ' }),
      h('button', { type: 'button', id: 'download-json', text: 'Result JSON',
        onclick: () => download(jobPath(jobId, '/result'), `${jobId}.json`).catch((e) => el.prepend(note('error', e.message))) }),
      (result.cases || []).filter((c) => c.shapes?.download).map((c) => h('button', {
        type: 'button', class: 'small', dataset: { shapes: c.name }, text: `Mode shapes ${c.name} (binary)`,
        onclick: () => download(c.shapes.download, `${c.name}.shapes.bin`).catch((e) => el.prepend(note('error', e.message))) })),
      [...frf.keys()].map((name) => h('a', { href: `#frf-${name}`, class: 'small', text: `FRF ${name} (CSV, SVG below)` }))),
    result.liquid ? h('section', { class: 'card' }, h('h2', { text: 'Liquid' }), liquidBlock(result)) : null,
    result.erd || result.rigid_body_mass ? h('section', { class: 'card two' },
      h('div', {}, h('h2', { text: 'ERD' }), erdBlock(result.erd)),
      h('div', {}, h('h2', { text: 'Rigid-body mass' }), scrollTable(rigidBodyMass(result.rigid_body_mass, components), 'rigid-body mass'))) : null,
    result.cases?.length ? h('section', { class: 'card', id: 'cases' }, h('h2', { text: 'Cases' }),
      tabs(result.cases.map((c) => ({ label: c.name, panel: casePanel(c, components) })), 'cases')) : null,
    shapes,
    frf.size ? h('section', { class: 'card', id: 'frf' }, h('h2', { text: 'Frequency response' }),
      [...frf.entries()].map(([name, series]) => {
        const s = frfSection(jobId, name, series, result.comparison?.outputs?.find((o) => o.name === name));
        s.id = `frf-${name}`;
        sections.push(s);
        return s;
      })) : null,
    h('section', { class: 'card' }, provenanceBlock(result.provenance),
      result.substructure_spec ? h('details', {}, h('summary', { text: 'Substructure entry (for an analysis\'s substructures)' }),
        h('pre', { class: 'code', text: JSON.stringify(result.substructure_spec, null, 1) })) : null,
      otherFields(result, SHOWN)));
  return () => sections.forEach((s) => s.close());
}

export function showJob(main, id) {
  const closing = new AbortController();
  let unrender = null;
  const title = h('h1', { text: id });
  const statusEl = h('div', { 'aria-live': 'polite', id: 'job-status' });
  const resultEl = h('div', { id: 'result' });
  clear(main, h('p', {}, h('a', { href: '/#jobs', 'data-link': '', text: '← all jobs' })),
    h('header', { class: 'job-head' }, title, h('code', { class: 'id', text: id })), statusEl, resultEl);
  document.title = `${id} · freefree`;

  async function cancel() {
    try {
      show(await api(jobPath(id, '/cancel'), { method: 'POST' }));
    } catch (e) {
      statusEl.append(note('error', e.message));
    }
  }

  let shownResult = false;
  function show(job) {
    title.textContent = job.name || job.id;
    document.title = `${job.name || job.id} · freefree`;
    clear(statusEl, statusBlock(job, cancel));
    if (job.status === 'succeeded' && !shownResult) {
      shownResult = true;
      resultEl.append(h('p', { class: 'muted', text: 'Loading the result…' }));
      api(jobPath(id, '/result'), { signal: closing.signal })
        .then((result) => { unrender = renderResult(resultEl, result, id); })
        .catch((e) => { if (e.name !== 'AbortError') clear(resultEl, note('error', e.message)); });
    }
  }

  api(jobPath(id), { signal: closing.signal }).then((job) => {
    show(job);
    if (ACTIVE.has(job.status)) {
      return followJob(id, show, { signal: closing.signal });
    }
    return null;
  }).catch((e) => {
    if (e.name === 'AbortError') return;
    clear(statusEl, note('error', e.status === 404 ? `No job with id ${id} (or not yours).` : e.message));
  });

  return () => { closing.abort(); unrender?.(); };
}
