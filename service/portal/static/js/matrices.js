// Matrices: uploads (drag and drop of files or folders, or a file picker) with what the service read from
// each file, and the list of the caller's matrices (GET /v1/matrices).

import { api, upload } from './api.js';
import { clear, h, note, scrollTable } from './dom.js';
import { bytes, shape, when } from './format.js';

const PATHS = 'freefree.uploadPaths';
export const UPLOADABLE = /\.(mtx|npy|npz|csv|op4)$/i;
const FORMATS = { mtx: 'Matrix Market', npy: 'NumPy .npy', npz: 'NumPy .npz', csv: 'CSV DOF table', op4: 'OUTPUT4' };

/** The caller's matrices, newest first, and the relative path each was uploaded from in this tab (so that
 * a spec's {"path": "vehicle/mass.npz"} finds the file dropped from vehicle/). Fires 'change'. */
export class Matrices extends EventTarget {
  constructor() {
    super();
    this.items = [];
    this.total = 0;
    this.next = null;
    this.error = null;
    this.paths = JSON.parse(sessionStorage.getItem(PATHS) || '{}');
  }

  async load() {
    try {
      const page = await api('/v1/matrices?limit=200');
      Object.assign(this, { items: page.matrices, total: page.total, next: page.next_page_token, error: null });
    } catch (e) {
      this.error = e;
    }
    this.changed();
  }

  async more() {
    const page = await api(`/v1/matrices?limit=200&page_token=${encodeURIComponent(this.next)}`);
    const known = new Set(this.items.map((m) => m.id));
    this.items.push(...page.matrices.filter((m) => !known.has(m.id)));
    this.next = page.next_page_token;
    this.changed();
  }

  added(entries, path) {
    for (const m of entries) this.paths[m.id] = path;
    sessionStorage.setItem(PATHS, JSON.stringify(this.paths));
    this.items.unshift(...entries);
    this.total += entries.length;
    this.changed();
  }

  pathOf(id) {
    return this.paths[id];
  }

  changed() {
    this.dispatchEvent(new Event('change'));
  }
}

/** One line on what the service found in an uploaded matrix: format, shape, symmetry or DOF count. */
export function describe(m) {
  const parts = [FORMATS[m.format] || m.format, shape(m.shape)];
  if (m.kind === 'dof_table') parts.push(`${m.n_dof} DOF`);
  else {
    if (m.symmetric !== null && m.symmetric !== undefined) parts.push(m.symmetric ? 'symmetric' : 'not symmetric');
    if (m.sparse !== null && m.sparse !== undefined) parts.push(m.sparse ? `sparse, ${m.nnz} non-zeros` : 'dense');
  }
  if (m.op4_name) parts.push(`OP4 name ${m.op4_name}`);
  return parts.join(' · ');
}

/** The files of a drop, read from the event before it returns (the browser empties the transfer after):
 * folders are walked, each file with its path relative to what was dropped. */
function dropped(transfer) {
  const entries = [...(transfer.items || [])].filter((i) => i.kind === 'file')
    .map((i) => (i.webkitGetAsEntry ? i.webkitGetAsEntry() : null));
  const files = [...(transfer.files || [])];
  if (!entries.length || entries.some((e) => !e)) {
    return Promise.resolve(files.map((file) => ({ file, path: file.name })));
  }
  const out = [];
  const read = (entry) => new Promise((resolve, reject) => entry.file(resolve, reject));
  const list = (reader) => new Promise((resolve, reject) => reader.readEntries(resolve, reject));
  async function walk(entry) {
    if (entry.isFile) out.push({ file: await read(entry), path: entry.fullPath.replace(/^\//, '') });
    else if (entry.isDirectory) {
      const reader = entry.createReader();
      for (let batch = await list(reader); batch.length; batch = await list(reader)) {
        for (const e of batch) await walk(e);
      }
    }
  }
  return Promise.all(entries.map(walk)).then(() => out);
}

function uploadRow(path) {
  const bar = h('progress', { max: '1', value: '0', 'aria-label': `upload of ${path}` });
  const detail = h('div', { class: 'detail' });
  const li = h('li', {}, h('span', { class: 'file', text: path }), bar, detail);
  return {
    li,
    progress: (f) => { bar.value = f; },
    done: (entries) => {
      bar.remove();
      li.classList.add('ok');
      detail.append(...entries.map((m) => h('div', {},
        h('strong', { text: m.name }), ': ', describe(m), ' ', h('code', { class: 'id', text: m.id }))));
    },
    failed: (err) => {
      bar.remove();
      li.classList.add('failed');
      detail.append(note('error', `${err.status ? `${err.status} ` : ''}${err.message}`));
    },
  };
}

function matrixTable(matrices) {
  const rows = matrices.items.map((m) => h('tr', {},
    h('td', {}, h('strong', { text: m.name }),
      matrices.pathOf(m.id) ? h('div', { class: 'muted small', text: matrices.pathOf(m.id) }) : null),
    h('td', { text: FORMATS[m.format] || m.format }),
    h('td', { class: 'num', text: shape(m.shape) }),
    h('td', { text: m.kind === 'dof_table' ? '—' : (m.symmetric ? 'yes' : 'no') }),
    h('td', { class: 'num', text: m.kind === 'dof_table' ? m.n_dof : '—' }),
    h('td', { class: 'num', text: m.nnz ?? '—' }),
    h('td', { class: 'num', text: bytes(m.bytes) }),
    h('td', { text: when(m.created_at) }),
    h('td', {}, h('code', { class: 'id', text: m.id }))));
  return h('table', { class: 'data', id: 'matrix-table' },
    h('thead', {}, h('tr', {}, ['Name', 'Format', 'Shape', 'Symmetric', 'DOF', 'Non-zeros', 'Size', 'Uploaded', 'ID']
      .map((t) => h('th', { scope: 'col', text: t })))),
    h('tbody', {}, rows));
}

export function matricesPanel(matrices) {
  const log = h('ul', { class: 'upload-log', 'aria-live': 'polite', id: 'upload-log' });
  const input = h('input', { type: 'file', multiple: true, id: 'upload-input', class: 'visually-hidden',
    tabindex: '-1', 'aria-hidden': 'true' });
  const zone = h('div', { class: 'dropzone', id: 'dropzone', role: 'button', tabindex: '0',
    'aria-describedby': 'upload-help' },
  h('strong', { text: 'Drop matrix files or a folder here' }), h('span', { text: ' or press to choose files' }),
  h('small', { id: 'upload-help',
    text: 'Matrix Market .mtx, NumPy .npy/.npz, Nastran .op4, and the CSV DOF table (grid,component,x,y,z)' }));
  // a folder by keyboard too: its files keep their paths (vehicle/mass.npz), which the templates name
  const folderInput = h('input', { type: 'file', multiple: true, webkitdirectory: true, id: 'upload-folder',
    class: 'visually-hidden', tabindex: '-1', 'aria-hidden': 'true' });
  const folderButton = h('button', { type: 'button', class: 'small', id: 'choose-folder', text: 'Choose a folder…',
    onclick: () => folderInput.click() });
  const list = h('div', { id: 'matrix-list' });

  async function uploadAll(files) {
    const skipped = files.filter((f) => !UPLOADABLE.test(f.path));
    if (skipped.length) {
      log.prepend(h('li', { class: 'skipped' }, `skipped (not a matrix file): ${skipped.map((f) => f.path).join(', ')}`));
    }
    for (const { file, path } of files.filter((f) => UPLOADABLE.test(f.path))) {
      const row = uploadRow(path);
      log.prepend(row.li);
      try {
        const entries = await upload(file, { onProgress: row.progress });
        row.done(entries);
        matrices.added(entries, path);
      } catch (err) {
        row.failed(err);
      }
    }
  }

  for (const picker of [input, folderInput]) {
    picker.addEventListener('change', () => {
      uploadAll([...picker.files].map((file) => ({ file, path: file.webkitRelativePath || file.name })));
      picker.value = '';
    });
  }
  zone.addEventListener('click', () => input.click());
  zone.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); input.click(); }
  });
  zone.addEventListener('dragover', (e) => { e.preventDefault(); zone.classList.add('over'); });
  zone.addEventListener('dragleave', () => zone.classList.remove('over'));
  zone.addEventListener('drop', (e) => {
    e.preventDefault();
    zone.classList.remove('over');
    dropped(e.dataTransfer).then(uploadAll);
  });

  matrices.addEventListener('change', () => {
    clear(list);
    if (matrices.error) { list.append(note('error', matrices.error.message)); return; }
    if (!matrices.items.length) { list.append(h('p', { class: 'muted', text: 'No matrices uploaded yet.' })); return; }
    list.append(h('p', { class: 'muted', text: `${matrices.total} matri${matrices.total === 1 ? 'x' : 'ces'}` }),
      scrollTable(matrixTable(matrices), 'uploaded matrices'));
    if (matrices.next) {
      list.append(h('button', { type: 'button', text: 'Show more',
        onclick: () => matrices.more().catch((e) => list.append(note('error', e.message))) }));
    }
  });

  return h('section', { class: 'card', id: 'matrices', 'aria-labelledby': 'matrices-title' },
    h('h2', { id: 'matrices-title', text: 'Matrices' }), zone, input, folderInput,
    h('p', { class: 'small' }, folderButton, h('span', { class: 'muted', text: ' (the example folders: beam/, vehicle/ and payload/)' })),
    log, list);
}
