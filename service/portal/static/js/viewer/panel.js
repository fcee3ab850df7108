// One view's controls and facts: which case and which mode (plain selects: keyboard and screen readers
// work as everywhere), the 3D stage, and the mode's frequency, eigenvalue, type and fluid energy fraction
// beside it, from the download's own header (the same numbers as the result's eigen table).

import { h, newId, note } from '../dom.js';
import { hz, num } from '../format.js';
import { kv } from '../result.js';

/** "1: 3.64 Hz, unstable" */
export function modeLabel(m) {
  const flag = m.unstable && m.type !== 'unstable' ? ' (unstable)' : '';
  return `${m.mode}: ${hz(m.frequency_hz)} Hz, ${m.type}${flag}`;
}

function drawnLine(shapes) {
  const head = shapes.header;
  const grids = head.decimated ? `${shapes.nGrids} of ${head.n_grids_model} grids (spread evenly)` : `${shapes.nGrids} grids`;
  const parts = [grids, `${shapes.edges.length / 2} lines`];
  if (shapes.surface.n) parts.push(`${shapes.surface.n} free-surface points`);
  const rotations = head.components.filter((c) => c > 3).length ? '; rotations are not drawn' : '';
  return `${parts.join(', ')}${rotations}`;
}

/** The panel of view `index` over `cases` (the result's cases that have shapes). */
export function viewPanel(index, cases) {
  const caseId = newId(`shapes-case-${index}`);
  const modeId = `shapes-mode-${index}`;
  const caseSelect = h('select', { id: caseId, 'data-role': 'case' },
    cases.map((c) => h('option', { value: c.name, text: c.name })));
  const modeSelect = h('select', { id: modeId, 'data-role': 'mode', disabled: true });
  const info = h('div', { class: 'mode-info', 'aria-live': 'polite' });
  const stage = h('div', { class: 'mode-stage' });
  const el = h('div', { class: 'mode-view', dataset: { view: String(index) } },
    h('div', { class: 'mode-pick' },
      h('label', { for: caseId, text: 'Case' }), caseSelect,
      h('label', { for: modeId, text: 'Mode' }), modeSelect),
    stage, info);

  return {
    el, stage, caseSelect, modeSelect,

    /** Fill the mode list from a case's shapes, `k` selected. */
    setModes(shapes, k) {
      modeSelect.replaceChildren(...shapes.modes.map((m, i) => h('option', { value: String(i), text: modeLabel(m) })));
      modeSelect.value = String(k);
      modeSelect.disabled = false;
    },

    showInfo(shapes, k) {
      const m = shapes.modes[k];
      info.replaceChildren(
        h('p', { class: 'mode-title' }, h('strong', { text: `${shapes.caseName}, mode ${m.mode}` })),
        kv([
          ['frequency', `${hz(m.frequency_hz)} Hz`],
          ['eigenvalue', `${num(m.eigenvalue, 7)} rad²/s²`],
          ['type', m.type],
          ['unstable', m.unstable ? 'yes' : 'no'],
          ['fluid kinetic-energy fraction', m.fluid_energy_fraction === null || m.fluid_energy_fraction === undefined
            ? null : num(m.fluid_energy_fraction, 3)],
        ], `mode ${m.mode} of ${shapes.caseName}`),
        h('p', { class: 'small muted', text: `Drawn: ${drawnLine(shapes)}.` }));
    },

    showError(message) {
      info.replaceChildren(note('error', message));
    },
  };
}
