// Submitting a job: a spec from a file or from an example template, its matrix references filled with the
// caller's uploads, edited as a form or as JSON, sent with an Idempotency-Key. A 422 is shown beside the
// field it names.

import { api } from './api.js';
import { clear, h, note } from './dom.js';
import { SpecForm } from './specform.js';

const DRAFT = 'freefree.draft';

/** A random UUID; crypto.randomUUID exists only in secure contexts (https, loopback), and the service may be
 * reached over plain http on a LAN. */
function newKey() {
  if (crypto.randomUUID) return crypto.randomUUID();
  const b = crypto.getRandomValues(new Uint8Array(16));
  b[6] = (b[6] & 0x0f) | 0x40;
  b[8] = (b[8] & 0x3f) | 0x80;
  const hex = [...b].map((x) => x.toString(16).padStart(2, '0')).join('');
  return `${hex.slice(0, 8)}-${hex.slice(8, 12)}-${hex.slice(12, 16)}-${hex.slice(16, 20)}-${hex.slice(20)}`;
}

export function submitPanel(matrices, onSubmitted) {
  const form = new SpecForm(matrices);
  const status = h('div', { id: 'submit-status', 'aria-live': 'polite' });
  const hint = h('p', { class: 'muted small', id: 'template-hint' });
  const templates = h('select', { id: 'template', 'aria-describedby': 'template-hint' },
    h('option', { value: '', text: '— choose an example —' }));
  const specFile = h('input', { type: 'file', id: 'spec-file', accept: '.json,application/json' });
  const json = h('textarea', { id: 'spec-json', class: 'code', rows: '24', spellcheck: 'false', hidden: true,
    'aria-label': 'job spec (JSON)' });
  const jsonError = h('div', { class: 'field-error', role: 'alert' });
  const viewForm = h('button', { type: 'button', 'aria-pressed': 'true', text: 'Form' });
  const viewJson = h('button', { type: 'button', 'aria-pressed': 'false', text: 'JSON' });
  const send = h('button', { type: 'submit', class: 'primary', id: 'submit-job', text: 'Submit job', disabled: true });
  const editor = h('div', { class: 'editor', hidden: true },
    h('div', { class: 'view-toggle', role: 'group', 'aria-label': 'edit the spec as' }, viewForm, viewJson),
    form.el, json, jsonError);
  let index = [];
  let retryKey = null;          // the Idempotency-Key to send again after an answer that never came

  function load(spec, source) {
    if (!spec || typeof spec !== 'object' || Array.isArray(spec)) throw new Error('a job spec is a JSON object');
    form.load(spec);
    editor.hidden = false;
    send.disabled = false;
    showForm();
    clear(status, note('info', `Loaded ${source}.`));
    retryKey = null;
  }

  form.addEventListener('change', () => {
    sessionStorage.setItem(DRAFT, JSON.stringify(form.spec));
    retryKey = null;
  });

  function showForm() {
    if (!json.hidden) {
      try {
        const spec = JSON.parse(json.value);
        form.load(spec);
      } catch (e) {
        jsonError.textContent = `Not valid JSON: ${e.message}`;
        return false;
      }
    }
    jsonError.textContent = '';
    json.hidden = true;
    form.el.hidden = false;
    viewForm.setAttribute('aria-pressed', 'true');
    viewJson.setAttribute('aria-pressed', 'false');
    return true;
  }

  function showJson() {
    json.value = JSON.stringify(form.spec, null, 2);
    json.hidden = false;
    form.el.hidden = true;
    viewForm.setAttribute('aria-pressed', 'false');
    viewJson.setAttribute('aria-pressed', 'true');
  }

  viewForm.addEventListener('click', showForm);
  viewJson.addEventListener('click', showJson);

  templates.addEventListener('change', async () => {
    const t = index.find((x) => x.id === templates.value);
    hint.textContent = t ? `Inputs: ${t.inputs}` : '';
    if (!t) return;
    try {
      load(await api(`/assets/templates/${t.file}`), `the example “${t.title}”`);
    } catch (e) {
      clear(status, note('error', `The example could not be loaded: ${e.message}`));
    }
  });

  async function readSpecFile(file) {
    try {
      load(JSON.parse(await file.text()), file.name);
    } catch (e) {
      clear(status, note('error', `${file.name}: ${e.message}`));
    }
  }
  specFile.addEventListener('change', () => { if (specFile.files[0]) readSpecFile(specFile.files[0]); specFile.value = ''; });

  async function submit(e) {
    e.preventDefault();
    if (!showForm()) return;
    form.clearErrors();
    clear(status);
    const problems = form.problems();
    if (problems.length) {
      problems.forEach((p) => form.showProblem(p));
      form.showProblem(problems[0]);
      status.append(note('error', `${problems.length} field${problems.length > 1 ? 's need' : ' needs'} attention before the job can be sent.`));
      return;
    }
    const key = retryKey || newKey();
    send.disabled = true;
    try {
      const job = await api('/v1/jobs', { method: 'POST', json: form.spec, headers: { 'Idempotency-Key': key } });
      retryKey = null;
      status.append(note('ok', 'Job ', h('a', { href: `/jobs/${encodeURIComponent(job.id)}`, 'data-link': '', text: job.name || job.id }),
        ` ${job.status} (${job.id}).`));
      onSubmitted(job);
    } catch (err) {
      if (err.status === 0 || err.status >= 500) retryKey = key;       // the same key again: never two jobs
      const placed = err.status === 422 ? form.showServiceError(err.body) : null;
      status.append(note('error', `${err.status ? `${err.status} ${err.code}: ` : ''}${err.message}`,
        placed ? ' (shown at the field)' : ''));
    } finally {
      send.disabled = false;
    }
  }

  api('/assets/templates/index.json').then((doc) => {
    index = doc.templates;
    templates.append(...index.map((t) => h('option', { value: t.id, text: t.title })));
  }).catch((e) => status.append(note('error', `The examples could not be listed: ${e.message}`)));

  const draft = sessionStorage.getItem(DRAFT);
  if (draft) {
    try { load(JSON.parse(draft), 'the draft of this tab'); } catch { sessionStorage.removeItem(DRAFT); }
  }

  const el = h('section', { class: 'card', id: 'submit', 'aria-labelledby': 'submit-title' },
    h('h2', { id: 'submit-title', text: 'Submit a job' }),
    h('form', { class: 'submit', novalidate: true, onsubmit: submit },
      h('div', { class: 'row' },
        h('div', {}, h('label', { for: 'template', text: 'From an example' }), templates),
        h('div', {}, h('label', { for: 'spec-file', text: 'or from a spec file' }), specFile)),
      hint,
      editor,
      h('div', { class: 'actions' }, send),
      status));
  el.addEventListener('dragover', (e) => { if ([...e.dataTransfer.types].includes('Files')) e.preventDefault(); });
  el.addEventListener('drop', (e) => {
    const file = [...e.dataTransfer.files].find((f) => /\.json$/i.test(f.name));
    if (file) { e.preventDefault(); readSpecFile(file); }
  });
  return { el, close() {} };
}
