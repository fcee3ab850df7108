// Tabs (WAI-ARIA pattern): arrow keys, Home and End move between tabs; the chosen panel shows.

import { h, newId } from './dom.js';

/** items: [{label, panel}] -> an element with a tab list and the panels. */
export function tabs(items, label) {
  const base = newId('tabs');
  const buttons = items.map((item, i) => h('button', {
    type: 'button', role: 'tab', id: `${base}-tab-${i}`, 'aria-controls': `${base}-panel-${i}`,
    'aria-selected': i === 0 ? 'true' : 'false', tabindex: i === 0 ? '0' : '-1', text: item.label }));
  const panels = items.map((item, i) => h('div', { role: 'tabpanel', id: `${base}-panel-${i}`,
    'aria-labelledby': `${base}-tab-${i}`, tabindex: '0', hidden: i !== 0, class: 'tabpanel' }, item.panel));

  function select(i, focus) {
    buttons.forEach((b, j) => {
      b.setAttribute('aria-selected', String(i === j));
      b.tabIndex = i === j ? 0 : -1;
      panels[j].hidden = i !== j;
    });
    if (focus) buttons[i].focus();
    panels[i].dispatchEvent(new Event('shown'));
  }

  buttons.forEach((b, i) => {
    b.addEventListener('click', () => select(i, false));
    b.addEventListener('keydown', (e) => {
      const n = buttons.length;
      const to = { ArrowRight: (i + 1) % n, ArrowLeft: (i - 1 + n) % n, Home: 0, End: n - 1 }[e.key];
      if (to === undefined) return;
      e.preventDefault();
      select(to, true);
    });
  });
  return h('div', { class: 'tabs' }, h('div', { role: 'tablist', 'aria-label': label, class: 'tablist' }, buttons), panels);
}
