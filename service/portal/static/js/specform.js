// A job spec as a form: every field of the spec an input (numbers, text, check boxes; lists as compact
// JSON), every matrix reference a choice among the caller's uploads. Inputs write into the spec as they
// change; a field the service names in a 422 gets the message beside it.

import { clear, h, newId } from './dom.js';
import { compactJson } from './format.js';
import { describe } from './matrices.js';
import { childPaths, errorFields, fits, isRef, matchUpload } from './refs.js';

function fieldBox(paths, ...children) {
  return h('div', { class: 'field', dataset: { path: paths.index, named: paths.named } }, ...children);
}

function getAt(obj, keys) {
  return keys.reduce((o, k) => o[k], obj);
}

export class SpecForm extends EventTarget {
  constructor(matrices) {
    super();
    this.matrices = matrices;
    this.spec = null;
    this.bad = new Map();          // index path -> local problem (a field that does not parse)
    this.slots = [];
    this.el = h('div', { class: 'specform' });
    matrices.addEventListener('change', () => this.refreshSlots());
  }

  load(spec) {
    this.spec = spec;
    this.bad.clear();
    this.slots = [];
    clear(this.el, this.group(spec, [], { index: '', named: '' }, true));
    this.refreshSlots();
    this.changed();
  }

  changed() {
    this.dispatchEvent(new Event('change'));
  }

  set(keys, value) {
    const parent = getAt(this.spec, keys.slice(0, -1));
    parent[keys[keys.length - 1]] = value;
    this.changed();
  }

  group(value, keys, paths, root = false) {
    const children = Object.keys(value).map((k) => {
      const key = Array.isArray(value) ? Number(k) : k;
      return this.node(value[key], [...keys, key], childPaths(paths, key, value), value);
    });
    if (root) return h('div', { class: 'fields' }, children);
    const legend = Array.isArray(value) ? `${paths.named} (${value.length})` : paths.named.split(/[.]/).pop();
    return h('fieldset', { class: 'group', dataset: { path: paths.index, named: paths.named } },
      h('legend', { text: legend }), h('div', { class: 'fields' }, children));
  }

  node(value, keys, paths, container) {
    if (isRef(value)) return this.slot(value, keys, paths);
    if (Array.isArray(value) && value.length && value.every((v) => v && typeof v === 'object' && !Array.isArray(v))) {
      return this.group(value, keys, paths);
    }
    if (value && typeof value === 'object' && !Array.isArray(value)) return this.group(value, keys, paths);
    const label = Array.isArray(container) ? `[${keys[keys.length - 1]}]` : String(keys[keys.length - 1]);
    return this.leaf(value, keys, paths, label);
  }

  leaf(value, keys, paths, label) {
    const id = newId('f');
    const msg = h('div', { class: 'field-error', id: `${id}-error`, role: 'alert' });
    const mark = (problem) => {
      if (problem) this.bad.set(paths.index, { paths, message: problem });
      else this.bad.delete(paths.index);
      msg.textContent = problem || '';
      input.setAttribute('aria-invalid', problem ? 'true' : 'false');
    };
    let input;
    if (typeof value === 'boolean') {
      input = h('input', { type: 'checkbox', id, checked: value, 'aria-describedby': msg.id });
      input.addEventListener('change', () => this.set(keys, input.checked));
      return fieldBox(paths, h('label', { class: 'check', for: id }, input, ` ${label}`), msg);
    }
    if (typeof value === 'number') {
      input = h('input', { type: 'text', inputmode: 'decimal', id, value: String(value), 'aria-describedby': msg.id });
      input.addEventListener('input', () => {
        const v = Number(input.value.trim());
        if (input.value.trim() === '' || !Number.isFinite(v)) { mark('a finite number'); return; }
        mark(null);
        this.set(keys, v);
      });
    } else if (Array.isArray(value)) {
      const text = compactJson(value);
      input = text.length > 70
        ? h('textarea', { id, rows: String(Math.min(6, Math.ceil(text.length / 70))), spellcheck: 'false', 'aria-describedby': msg.id })
        : h('input', { type: 'text', id, value: text, spellcheck: 'false', 'aria-describedby': msg.id });
      input.value = text;
      input.addEventListener('input', () => {
        let v;
        try { v = JSON.parse(input.value); } catch { v = undefined; }
        if (!Array.isArray(v)) { mark('a JSON list, e.g. [[1, 2], [11, 2]]'); return; }
        mark(null);
        this.set(keys, v);
      });
    } else {
      input = h('input', { type: 'text', id, value: value ?? '', placeholder: value === null ? 'null' : null,
        'aria-describedby': msg.id });
      input.addEventListener('input', () => this.set(keys, value === null && input.value === '' ? null : input.value));
    }
    return fieldBox(paths, h('label', { for: id, text: label }), input, msg);
  }

  slot(ref, keys, paths) {
    const id = newId('slot');
    const select = h('select', { id, 'aria-describedby': `${id}-how ${id}-error` });
    const how = h('div', { class: 'muted small', id: `${id}-how` });
    const msg = h('div', { class: 'field-error', id: `${id}-error`, role: 'alert' });
    const slot = { ref: { ...ref }, keys, paths, select, how, msg, chosen: ref.id || null, auto: !ref.id };
    select.addEventListener('change', () => {
      slot.chosen = select.value || null;
      slot.auto = false;
      msg.textContent = '';
      this.applySlot(slot);
    });
    this.slots.push(slot);
    return fieldBox(paths, h('label', { for: id }, h('span', { class: 'slot-label', text: paths.named.split('.').pop() }),
      ref.path ? h('span', { class: 'muted small', text: ` (spec file: ${ref.path}${ref.name ? `, ${ref.name}` : ''})` }) : null),
    select, how, msg);
  }

  /** The slot's choice into the spec: {"id": ...} (with the OP4 matrix name kept), or the original
   * reference while nothing is chosen. */
  applySlot(slot) {
    const ref = slot.chosen ? { id: slot.chosen, ...(slot.ref.name ? { name: slot.ref.name } : {}) } : slot.ref;
    this.set(slot.keys, ref);
  }

  /** Options from the current uploads; a slot nobody chose yet is matched again (new uploads may fit). */
  refreshSlots() {
    const all = this.matrices.items;
    for (const slot of this.slots) {
      if (slot.auto) {
        const m = matchUpload(slot.ref, slot.paths.named, all, (mid) => this.matrices.pathOf(mid));
        slot.chosen = m ? m.id : null;
        slot.how.textContent = m ? `filled in: ${m.how}` : (slot.ref.path ? 'no upload matches this file yet' : '');
      } else if (slot.chosen) {
        slot.how.textContent = '';
      }
      const options = all.filter((m) => fits(m, slot.paths.named) || m.id === slot.chosen);
      if (slot.chosen && !options.some((m) => m.id === slot.chosen)) options.unshift({ id: slot.chosen, name: slot.chosen, unknown: true });
      clear(slot.select, h('option', { value: '', text: '— choose an upload —' }),
        options.map((m) => h('option', { value: m.id, selected: m.id === slot.chosen,
          text: m.unknown ? `${m.id} (not in your list)` : `${m.name} · ${describe(m)} · …${m.id.slice(-6)}` })));
      select(slot);
      this.applySlot(slot);
    }
    function select(slot) { slot.select.value = slot.chosen || ''; }
  }

  /** Local problems before sending: fields that do not parse, references without an upload. */
  problems() {
    const out = [...this.bad.values()];
    for (const s of this.slots) {
      if (!s.chosen) out.push({ paths: s.paths, message: `choose an uploaded matrix${s.ref.path ? ` (the spec file names ${s.ref.path})` : ''}` });
    }
    return out;
  }

  clearErrors() {
    for (const e of this.el.querySelectorAll('.field-error.service')) { e.textContent = ''; e.classList.remove('service'); }
    for (const e of this.el.querySelectorAll('.has-error')) e.classList.remove('has-error');
  }

  /** Put a message beside the field at `paths` (or the one a 422 body names); the field's box, or null if
   * the spec has no such field. */
  showAt(fieldEl, message) {
    const box = fieldEl.closest('.field, fieldset');
    box.classList.add('has-error');
    let msg = box.querySelector(':scope > .field-error');
    if (!msg) {
      msg = h('div', { class: 'field-error', role: 'alert' });
      box.querySelector(':scope > legend')?.after(msg);
    }
    msg.textContent = message;
    msg.classList.add('service');
    box.scrollIntoView({ block: 'center' });
    box.querySelector('input, select, textarea')?.focus({ preventScroll: true });
    return box;
  }

  find(named, index) {
    const all = [...this.el.querySelectorAll('[data-path]')];
    for (const n of named) { const el = all.find((e) => e.dataset.named === n); if (el) return el; }
    for (const i of index) { const el = all.find((e) => e.dataset.path === i); if (el) return el; }
    return null;
  }

  showServiceError(body) {
    const { named, index } = errorFields(body);
    const el = this.find(named, index);
    return el ? this.showAt(el, body.message) : null;
  }

  showProblem(p) {
    const el = this.find([p.paths.named], [p.paths.index]);
    return el ? this.showAt(el, p.message) : null;
  }
}
