// A job's result as tables: per case the eigen table, the control block, the residual and the solver
// block; the ERD and rigid-body mass; a liquid job's liquid; provenance. All from the one result JSON.

import { h, scrollTable } from './dom.js';
import { compactJson, component, hz, num } from './format.js';

/** A two-column table of [label, value] rows (values: text or nodes); null values are left out. */
export function kv(rows, label) {
  const body = rows.filter(([, v]) => v !== null && v !== undefined)
    .map(([k, v]) => h('tr', {}, h('th', { scope: 'row', text: k }), h('td', {}, v instanceof Node ? v : String(v))));
  return h('table', { class: 'kv', 'aria-label': label }, h('tbody', {}, body));
}

function value(v) {
  if (typeof v === 'number') return num(v);
  if (v === null || v === undefined) return '—';
  if (typeof v === 'object') return compactJson(v);
  return String(v);
}

/** A square matrix over DOF components (K_rr and the like), rows and columns labelled by `components`
 * (the ERD components; 'xyz' for an inertia tensor). */
export function componentMatrix(m, components, caption) {
  if (!Array.isArray(m)) return null;
  let labels = m.map((_, i) => String(i + 1));
  if (Array.isArray(components) && components.length === m.length) labels = components.map(component);
  else if (components === 'xyz' && m.length === 3) labels = ['x', 'y', 'z'];
  return h('table', { class: 'data matrix' }, h('caption', { text: caption }),
    h('thead', {}, h('tr', {}, h('td'), labels.map((l) => h('th', { scope: 'col', text: l })))),
    h('tbody', {}, m.map((row, i) => h('tr', {}, h('th', { scope: 'row', text: labels[i] }),
      row.map((x) => h('td', { class: 'num', text: num(x) }))))));
}

function eigenvalue(m) {
  if (m.eigenvalue_imag === undefined || m.eigenvalue_imag === 0) return num(m.eigenvalue, 7);
  return `${num(m.eigenvalue, 7)} ${m.eigenvalue_imag < 0 ? '−' : '+'} ${num(Math.abs(m.eigenvalue_imag), 5)} i`;
}

function pct(x) {
  return x === null || x === undefined ? '' : ` (${(100 * x).toFixed(1)} %)`;
}

export function eigenTable(c) {
  const comps = Object.keys(c.modes[0]?.effective_mass || {});
  const fluid = c.modes.some((m) => m.fluid_energy_fraction !== undefined);
  const sums = comps.map((k) => c.modes.reduce((s, m) => s + (m.effective_mass[k] || 0), 0));
  const fractions = comps.map((k) => c.modes.reduce((s, m) => s + (m.effective_mass_fraction?.[k] || 0), 0));
  const head = ['Mode', 'Frequency (Hz)', 'Eigenvalue (rad²/s²)', 'Type', 'Unstable',
    ...(fluid ? ['Fluid KE fraction'] : []), ...comps.map((k) => `Effective mass ${component(Number(k))}`)];
  const rows = c.modes.map((m) => h('tr', { class: m.unstable ? 'unstable' : null },
    h('td', { class: 'num', text: m.mode }),
    h('td', { class: 'num', text: hz(m.frequency_hz) }),
    h('td', { class: 'num', text: eigenvalue(m) }),
    h('td', { text: m.type }),
    h('td', { text: m.unstable ? 'yes' : 'no' }),
    fluid ? h('td', { class: 'num', text: num(m.fluid_energy_fraction, 3) }) : null,
    comps.map((k) => h('td', { class: 'num', text: num(m.effective_mass[k], 4) + pct(m.effective_mass_fraction?.[k]) }))));
  return h('table', { class: 'data eigen' },
    h('caption', { text: `Eigen table: ${c.modes.length} modes (effective masses about the ERD point, share of the rigid-body mass)` }),
    h('thead', {}, h('tr', {}, head.map((t) => h('th', { scope: 'col', text: t })))),
    h('tbody', {}, rows),
    h('tfoot', {}, h('tr', {}, h('th', { scope: 'row', colspan: String(fluid ? 6 : 5), text: 'sum over these modes' }),
      comps.map((k, i) => h('td', { class: 'num', text: num(sums[i], 4) + pct(fractions[i]) })))));
}

export function controlBlock(ctrl, components) {
  if (!ctrl) {
    return h('p', { class: 'muted', text: 'No control in this case: K_rr is left as it is (its residual moments X\'KX are below).' });
  }
  return h('div', { class: 'blocks' },
    kv([['method', ctrl.method === 'force' ? 'rigid-body force method' : ctrl.method === 'strain_energy' ? 'strain-energy method' : ctrl.method],
      ['relative difference of the two methods\' K_rr\'', num(ctrl.methods_relative_difference, 3)]], 'control'),
    h('div', { class: 'matrices' },
      componentMatrix(ctrl.krr_before, components, 'K_rr before control'),
      componentMatrix(ctrl.krr_after, components, 'K_rr after control'),
      componentMatrix(ctrl.moment_stiffness, components, 'control moment stiffness'),
      componentMatrix(ctrl.strain_energy_before, components, 'rigid-body strain energy before control'),
      componentMatrix(ctrl.krr_after_force, components, 'K_rr\' (rigid-body force method)'),
      componentMatrix(ctrl.krr_after_strain_energy, components, 'K_rr\' (strain-energy method)')));
}

export function residualBlock(res, components) {
  if (!res) return null;
  const norms = res.force_norm ? Object.entries(res.force_norm).map(([k, v]) => [`||K X_r||, ${component(Number(k))}`, num(v, 4)]) : [];
  return h('div', { class: 'blocks' }, norms.length ? kv(norms, 'residual forces') : null,
    componentMatrix(res.moments, components, 'residual moments X\'KX'));
}

const SOLVER_LABELS = {
  method: 'method', library: 'library', backend: 'factorization', shift: 'shift σ (rad²/s²)',
  sturm_check: 'Sturm check', max_relative_residual: 'max relative residual', seconds: 'seconds',
  n_negative_pivots: 'negative pivots', shift_retries: 'shift retries', factorizations: 'factorizations',
};

export function solverBlock(solver) {
  if (!solver) return null;
  return kv(Object.entries(solver).map(([k, v]) => [SOLVER_LABELS[k] || k, value(v)]), 'solver');
}

export function caseSummary(c) {
  return kv([
    ['prestress', c.prestress?.length ? c.prestress.join(' + ') : 'none'],
    ['symmetric', c.symmetric === undefined ? null : (c.symmetric ? 'yes' : `no (asymmetry ${num(c.stiffness_asymmetry, 3)})`)],
    ['controlled', c.control ? 'yes' : 'no'],
    ['max rigid-body frequency (quality figure)', c.max_rigid_frequency_hz === undefined ? null : `${num(c.max_rigid_frequency_hz, 3)} Hz`],
    ['rigid-body mode frequencies', c.rigid_mode_frequencies_hz ? `${c.rigid_mode_frequencies_hz.map((f) => num(f, 3)).join(', ')} Hz` : null],
    ['case seconds', c.seconds === undefined ? null : num(c.seconds, 3)],
  ], 'case');
}

export function erdBlock(erd) {
  if (!erd) return null;
  return kv([
    ['ERD point', compactJson(erd.point)],
    ['components', erd.components?.map(component).join(', ')],
    ['c-set', erd.cset ? erd.cset.map(([g, c]) => `${g}/${c}`).join(', ') : null],
    ['DOF', erd.n_dof],
    ['ERD system size', erd.n_erd_system],
  ], 'ERD');
}

export function rigidBodyMass(rbm, components) {
  if (!rbm) return null;
  const xyz = (v) => (Array.isArray(v) ? v.map((x) => num(x)).join(', ') : null);
  return h('div', { class: 'blocks' },
    componentMatrix(rbm.matrix, rbm.components || components, 'rigid-body mass X\'MX about the ERD point'),
    kv([['mass (x, y, z)', xyz(rbm.mass)], ['c.g. (x, y, z)', xyz(rbm.cg)]], 'rigid-body mass'),
    rbm.inertia_about_point ? componentMatrix(rbm.inertia_about_point, 'xyz', 'inertia about the ERD point') : null,
    rbm.inertia_about_cg ? componentMatrix(rbm.inertia_about_cg, 'xyz', 'inertia about the c.g.') : null);
}

export function liquidBlock(result) {
  const q = result.liquid;
  const scalars = Object.entries(q).filter(([, v]) => !Array.isArray(v) || v.every((x) => typeof x === 'number'))
    .filter(([k, v]) => k !== 'sloshing_frequencies_hz' && (typeof v !== 'object' || Array.isArray(v)));
  const stored = Object.entries(result.matrices || {}).map(([k, ref]) => [k, ref.id || ref.path || compactJson(ref)]);
  return h('div', { class: 'blocks' },
    kv(scalars.map(([k, v]) => [k, value(v)]), 'liquid'),
    q.sloshing_frequencies_hz ? h('p', {}, h('strong', { text: 'Sloshing frequencies, tank held fixed: ' }),
      `${q.sloshing_frequencies_hz.map(hz).join(', ')} Hz`) : null,
    componentMatrix(q.rigid_inertia_cg, 'xyz', 'rigid inertia about the c.g.'),
    componentMatrix(q.potential_inertia_cg, 'xyz', 'potential-flow inertia about the c.g.'),
    stored.length ? h('div', {}, h('h3', { text: 'Stored matrices' }), kv(stored, 'stored matrices')) : null);
}

export function provenanceBlock(p) {
  if (!p) return null;
  return h('details', {}, h('summary', { text: 'Provenance: inputs, versions, wall time' }),
    kv([['created', p.created_at], ['wall seconds', num(p.wall_seconds, 3)],
      ...Object.entries(p.versions || {}).map(([k, v]) => [k, v ?? '—'])], 'versions'),
    scrollTable(kv(Object.entries(p.inputs || {}).map(([k, v]) => [k, `${v.ref?.id || v.ref?.path || ''}  sha256 ${v.sha256}`]), 'inputs'), 'inputs'));
}

/** The fields of a result no block above shows, as JSON (a reduce job's, say). */
export function otherFields(result, shown) {
  const rest = Object.fromEntries(Object.entries(result).filter(([k]) => !shown.has(k)));
  if (!Object.keys(rest).length) return null;
  return h('details', {}, h('summary', { text: `Other fields: ${Object.keys(rest).join(', ')}` }),
    h('pre', { class: 'code', text: JSON.stringify(rest, null, 1) }));
}
