// A job's status as a badge and a progress bar (shared by the job list and a job's page).

import { h } from './dom.js';

export function badge(status) {
  return h('span', { class: `badge ${status}`, text: status });
}

export function progress(job) {
  const p = job.progress || { stage: '', fraction: 0 };
  const pct = Math.round((p.fraction || 0) * 100);
  return h('div', { class: 'progress' },
    h('progress', { max: '100', value: String(pct), 'aria-label': `progress: ${p.stage} ${pct} %` }),
    h('span', { class: 'small', text: `${p.stage || ''} ${pct} %` }));
}
