// What the colours and lines of the views mean: the colour scale of displacement magnitude (the stops of
// colormap.js, drawn by portal.css as .colour-scale) and the grey undeformed model.

import { h } from '../dom.js';

export function colourScale() {
  return h('div', { class: 'mode-legend small' },
    h('span', { text: 'at rest' }),
    h('span', { class: 'colour-scale', role: 'img',
      'aria-label': 'colour scale: dark blue at rest, through teal and yellow, to red at the mode\'s largest displacement' }),
    h('span', { text: 'largest displacement of the mode' }),
    h('span', { class: 'muted', text: 'Grey: the undeformed model (and a liquid\'s level surface). Axes at the ERD '
      + 'point: x red, y green, z blue. Translations move the grids, a free surface moves by its heights.' }));
}
