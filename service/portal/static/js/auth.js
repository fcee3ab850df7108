// Sign-in with an API key, asked only when the service has keys configured (GET /v1/auth says so).

import { api, apiKey } from './api.js';
import { clear, h, note } from './dom.js';

/** The service's AuthInfo for the key held now. */
export function authInfo() {
  return api('/v1/auth');
}

/** Resolves with the AuthInfo once the caller may use the API: at once without keys configured or with a
 * known key in session storage, else after the sign-in form in `main` is answered with a known key. */
export async function signedIn(main) {
  const info = await authInfo();
  if (!info.auth_required || info.authenticated) return info;
  apiKey.clear();
  return new Promise((resolve) => {
    const input = h('input', { type: 'password', id: 'api-key', name: 'api-key', autocomplete: 'current-password',
      required: true, spellcheck: 'false', 'aria-describedby': 'api-key-help' });
    const status = h('div', { 'aria-live': 'polite' });
    const form = h('form', { class: 'card signin', 'aria-labelledby': 'signin-title' },
      h('h1', { id: 'signin-title', text: 'Sign in' }),
      h('p', { id: 'api-key-help', class: 'muted',
        text: 'This service wants an API key (FREEFREE_API_KEYS). It is kept in this tab\'s session storage ' +
              'and sent as "Authorization: Bearer".' }),
      h('label', { for: 'api-key', text: 'API key' }), input,
      h('button', { type: 'submit', class: 'primary', text: 'Sign in' }), status);
    form.addEventListener('submit', async (e) => {
      e.preventDefault();
      clear(status);
      apiKey.set(input.value.trim());
      try {
        const next = await authInfo();
        if (next.authenticated) { resolve(next); return; }
        apiKey.clear();
        status.append(note('error', 'The service does not know this key.'));
      } catch (err) {
        apiKey.clear();
        status.append(note('error', err.message));
      }
      input.select();
    });
    clear(main, form);
    input.focus();
  });
}

/** The header's "signed in as …" line with its sign-out button. */
export function showWho(el, info, onSignOut) {
  clear(el);
  if (!info.auth_required) {
    el.append(h('span', { class: 'muted', text: 'no API keys configured (local)' }));
    return;
  }
  el.append(h('span', { text: `signed in as ${info.principal}` }), ' ',
    h('button', { type: 'button', class: 'link', text: 'Sign out',
      onclick: () => { apiKey.clear(); onSignOut(); } }));
}
