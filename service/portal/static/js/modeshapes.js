// The "Mode shapes" card of a job's page: the 3D viewer when the result's cases carry mode shapes (loaded
// with three.js only then: a page without shapes fetches none of it), otherwise how to ask for them.

import { clear, h, note } from './dom.js';
import { shapesLoader } from './shapes.js';

function howToAsk() {
  return note('info', 'This result has no mode shapes to view in 3D. Ask for them in the job spec with ',
    h('code', { text: '"eigen": {"shapes": {"modes": 10}}' }),
    ' (the first 10 modes of every case; "max_grids" thins out a large model); a drawing of the model (',
    h('code', { text: 'model.drawing' }), ', element connectivity) adds its lines.');
}

/** The card (a section with close()), or null for a result without cases (a liquid or reduce job). */
export function modeShapesSection(result) {
  if (!result.cases?.length) return null;
  const cases = result.cases.filter((c) => c.shapes?.download);
  const section = h('section', { class: 'card', id: 'mode-shapes' }, h('h2', { text: 'Mode shapes' }));
  section.close = () => {};
  if (!cases.length) {
    section.append(howToAsk());
    return section;
  }
  const body = h('div', { class: 'mode-shapes' }, h('p', { class: 'muted', text: 'Loading the 3D viewer…' }));
  section.append(body);
  let closed = false;
  let viewer = null;
  import('./viewer/viewer.js')
    .then(({ createViewer }) => {
      if (!closed) viewer = createViewer(body, { cases, erdPoint: result.erd?.point, load: shapesLoader() });
    })
    .catch((e) => clear(body, note('error', `The 3D viewer did not load: ${e.message}`)));
  section.close = () => {
    closed = true;
    viewer?.close();
  };
  return section;
}
