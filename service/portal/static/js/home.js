// The home page: submit a job, upload and list matrices, the job list. Returns the page's clean-up.

import { clear, h } from './dom.js';
import { jobsPanel } from './jobs.js';
import { Matrices, matricesPanel } from './matrices.js';
import { submitPanel } from './submit.js';

export function showHome(main) {
  document.title = 'freefree';
  const matrices = new Matrices();
  const jobs = jobsPanel({ onSucceeded: () => matrices.load() });
  const submit = submitPanel(matrices, (job) => jobs.added(job));
  clear(main,
    h('h1', { class: 'visually-hidden', text: 'freefree portal' }),
    h('div', { class: 'home' }, submit.el, matricesPanel(matrices)),
    jobs.el);
  matrices.load();
  return () => { jobs.close(); submit.close(); };
}
