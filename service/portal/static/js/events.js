// Server-sent events read through fetch, so the API key goes with them (EventSource cannot send a header).

import { authHeaders, errorOf, jobPath } from './api.js';
import { sleep } from './dom.js';

export const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);
export const ACTIVE = new Set(['queued', 'running']);

/** Read an event stream to its end, calling onEvent({type, id, data}) for each event. */
export async function readEvents(path, onEvent, { signal } = {}) {
  const res = await fetch(path, { headers: authHeaders({ Accept: 'text/event-stream' }), signal, cache: 'no-store' });
  if (!res.ok) throw await errorOf(res);
  const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  let event = {};
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += value;
    let end;
    while ((end = buffer.indexOf('\n')) >= 0) {
      const line = buffer.slice(0, end).replace(/\r$/, '');
      buffer = buffer.slice(end + 1);
      if (line === '') {
        if (event.data !== undefined) onEvent({ type: event.type || 'message', id: event.id, data: event.data });
        event = {};
      } else if (!line.startsWith(':')) {               // a comment (the keep-alive) is skipped
        const colon = line.indexOf(':');
        const field = colon < 0 ? line : line.slice(0, colon);
        const val = colon < 0 ? '' : line.slice(colon + 1).replace(/^ /, '');
        if (field === 'data') event.data = event.data === undefined ? val : `${event.data}\n${val}`;
        else if (field === 'event') event.type = val;
        else if (field === 'id') event.id = val;
      }
    }
  }
}

/** Follow one job's status events until it ends (reconnecting, with a growing pause, if the stream drops
 * first); onStatus gets each JobStatus. Resolves with the last status seen. */
export async function followJob(id, onStatus, { signal }) {
  let last = null;
  let pause = 1000;
  while (!signal.aborted) {
    try {
      await readEvents(jobPath(id, '/events'), (ev) => {
        if (ev.type !== 'status') return;
        last = JSON.parse(ev.data);
        onStatus(last);
      }, { signal });
      if (last && TERMINAL.has(last.status)) return last;
    } catch (e) {
      if (signal.aborted || e.name === 'AbortError') return last;
      if (e.status >= 400 && e.status < 500) throw e;       // gone or not ours: no point in retrying
    }
    await sleep(pause, signal);
    pause = Math.min(pause * 2, 15000);
  }
  return last;
}
