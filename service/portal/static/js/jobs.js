// The job list: status and progress, kept live by the jobs' event streams; cancel.

import { api, jobPath } from './api.js';
import { clear, h, note, scrollTable, sleep } from './dom.js';
import { ACTIVE, followJob } from './events.js';
import { duration, when } from './format.js';
import { badge, progress } from './status.js';

// a browser opens at most six connections to one HTTP/1.1 host: a few streams leave room for the rest;
// the active jobs beyond them are brought up to date by reading the list again
const MAX_STREAMS = 3;
const REFRESH_MS = 5000;
const PAGE = 25;

/** onSucceeded(job): a job in the list has just succeeded (a reduce or liquid job stored new matrices). */
export function jobsPanel({ onSucceeded } = {}) {
  const jobs = new Map();            // id -> JobStatus
  const order = [];                  // ids, newest first
  const streams = new Map();         // id -> AbortController
  const unfollowable = new Set();    // ids whose stream was refused (read again with the list instead)
  const closing = new AbortController();
  let next = null;
  let filter = '';
  const body = h('tbody', {});
  const msg = h('div', { 'aria-live': 'polite' });
  const more = h('button', { type: 'button', text: 'Show more', hidden: true });
  const statusFilter = h('select', { id: 'job-filter' },
    ['', 'queued', 'running', 'succeeded', 'failed', 'cancelled'].map((s) => h('option', { value: s, text: s || 'all' })));

  function row(job) {
    const cancel = ACTIVE.has(job.status)
      ? h('button', { type: 'button', class: 'small', text: 'Cancel', 'aria-label': `cancel ${job.name || job.id}`,
        onclick: () => cancelJob(job.id) })
      : null;
    return h('tr', { dataset: { id: job.id, status: job.status } },
      h('td', {}, h('a', { href: `/jobs/${encodeURIComponent(job.id)}`, 'data-link': '', text: job.name || job.id }),
        h('div', {}, h('code', { class: 'id', text: job.id }))),
      h('td', {}, badge(job.status), job.error ? h('div', { class: 'small error-text', text: job.error.message }) : null),
      h('td', {}, progress(job)),
      h('td', { text: when(job.created_at) }),
      h('td', { class: 'num', text: job.started_at ? duration(job.started_at, job.finished_at) : '—' }),
      h('td', { class: 'num', text: job.attempts }),
      h('td', {}, cancel));
  }

  function render() {
    clear(body, ...order.map((id) => row(jobs.get(id))));
    if (!order.length) body.append(h('tr', {}, h('td', { colspan: '7', class: 'muted', text: 'No jobs yet.' })));
    more.hidden = !next;
  }

  function update(job) {
    if (!jobs.has(job.id)) return;
    const was = jobs.get(job.id).status;
    jobs.set(job.id, job);
    if (job.status === 'succeeded' && was !== 'succeeded') onSucceeded?.(job);
    const old = body.querySelector(`tr[data-id="${CSS.escape(job.id)}"]`);
    if (old) old.replaceWith(row(job));
    if (!ACTIVE.has(job.status)) streams.get(job.id)?.abort();
  }

  function follow() {
    for (const id of order) {
      if (streams.size >= MAX_STREAMS) break;
      if (streams.has(id) || unfollowable.has(id) || !ACTIVE.has(jobs.get(id).status)) continue;
      const ac = new AbortController();
      closing.signal.addEventListener('abort', () => ac.abort(), { once: true });
      streams.set(id, ac);
      followJob(id, update, { signal: ac.signal })
        .catch((e) => { unfollowable.add(id); msg.replaceChildren(note('error', `${id}: ${e.message}`)); })
        .finally(() => {
          if (streams.get(id) === ac) streams.delete(id);
          if (!closing.signal.aborted) follow();
        });
    }
  }

  async function refresher() {
    while (!closing.signal.aborted) {
      await sleep(REFRESH_MS, closing.signal);
      const unfollowed = order.some((id) => ACTIVE.has(jobs.get(id).status) && !streams.has(id));
      if (!unfollowed || closing.signal.aborted) continue;
      try {
        const page = await api(`/v1/jobs?limit=${Math.max(PAGE, order.length)}${filter ? `&status=${filter}` : ''}`,
          { signal: closing.signal });
        page.jobs.forEach(update);
      } catch { /* the next round tries again */ }
    }
  }

  async function load() {
    try {
      const page = await api(`/v1/jobs?limit=${PAGE}${filter ? `&status=${filter}` : ''}`, { signal: closing.signal });
      for (const ac of streams.values()) ac.abort();
      jobs.clear();
      order.length = 0;
      page.jobs.forEach((j) => { jobs.set(j.id, j); order.push(j.id); });
      next = page.next_page_token;
      clear(msg);
      render();
      follow();
    } catch (e) {
      if (e.name !== 'AbortError') msg.replaceChildren(note('error', e.message));
    }
  }

  more.addEventListener('click', async () => {
    try {
      const page = await api(`/v1/jobs?limit=${PAGE}&page_token=${encodeURIComponent(next)}${filter ? `&status=${filter}` : ''}`);
      page.jobs.filter((j) => !jobs.has(j.id)).forEach((j) => { jobs.set(j.id, j); order.push(j.id); });
      next = page.next_page_token;
      render();
      follow();
    } catch (e) {
      msg.replaceChildren(note('error', e.message));
    }
  });

  async function cancelJob(id) {
    try {
      update(await api(jobPath(id, '/cancel'), { method: 'POST' }));
    } catch (e) {
      msg.replaceChildren(note('error', `${id}: ${e.message}`));
    }
  }

  statusFilter.addEventListener('change', () => { filter = statusFilter.value; load(); });

  const table = h('table', { class: 'data', id: 'job-table' },
    h('thead', {}, h('tr', {}, ['Job', 'Status', 'Progress', 'Submitted', 'Run time', 'Attempts', '']
      .map((t) => h('th', { scope: 'col', text: t })))), body);
  const el = h('section', { class: 'card', id: 'jobs', 'aria-labelledby': 'jobs-title' },
    h('div', { class: 'title-row' }, h('h2', { id: 'jobs-title', text: 'Jobs' }),
      h('label', { for: 'job-filter', class: 'small', text: 'status ' }), statusFilter,
      h('button', { type: 'button', class: 'small', text: 'Reload', onclick: load })),
    msg, scrollTable(table, 'jobs'), more);

  load();
  refresher();
  return {
    el,
    added(job) {
      if (filter && job.status !== filter) return;
      if (!jobs.has(job.id)) order.unshift(job.id);
      jobs.set(job.id, job);
      render();
      follow();
    },
    close() { closing.abort(); },
  };
}
