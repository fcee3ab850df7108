// DOM helpers. Elements are built with h(), never from HTML strings, so whatever the service or a spec
// file says (names, messages) always lands as text.

export function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') el.className = v;
    else if (k === 'text') el.textContent = v;
    else if (k === 'dataset') Object.assign(el.dataset, v);
    else if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2), v);
    else if (v === true) el.setAttribute(k, '');
    else el.setAttribute(k, String(v));
  }
  return append(el, children);
}

export function append(el, children) {
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : String(c));
  }
  return el;
}

/** Empty `el`, then append `children` as h() does (arrays flattened, null left out). */
export function clear(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

let uid = 0;
/** A fresh element id with a readable prefix (labels and aria-* references need ids). */
export function newId(prefix) {
  uid += 1;
  return `${prefix}-${uid}`;
}

/** A table in a horizontally scrolling wrapper, so a wide table never widens the page. */
export function scrollTable(table, label) {
  return h('div', { class: 'table-scroll', role: 'region', 'aria-label': label, tabindex: '0' }, table);
}

/** A message line: kind 'error' | 'ok' | 'info'. */
export function note(kind, ...children) {
  return h('p', { class: `note ${kind}`, role: kind === 'error' ? 'alert' : null }, ...children);
}

export function sleep(ms, signal) {
  return new Promise((resolve) => {
    const t = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => { clearTimeout(t); resolve(); }, { once: true });
  });
}
