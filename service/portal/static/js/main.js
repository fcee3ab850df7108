// The portal's entry: sign in if the service wants a key, then show the page the address names
// ("/" the home page, "/jobs/{id}" a job's page); links marked data-link change pages without a reload.

import { signedIn, showWho } from './auth.js';
import { clear } from './dom.js';
import { showHome } from './home.js';
import { showJob } from './jobpage.js';

const main = document.getElementById('main');
const who = document.getElementById('who');
let leave = null;          // the shown page's clean-up (open event streams)
let routing = 0;
let shownPath = null;      // a move within the page (#fragment) shows no new page

async function route() {
  const turn = ++routing;
  shownPath = location.pathname;
  leave?.();
  leave = null;
  clear(who);
  const info = await signedIn(main);
  if (turn !== routing) return;
  showWho(who, info, route);
  const job = /^\/jobs\/([^/]+)\/?$/.exec(location.pathname);
  leave = job ? showJob(main, decodeURIComponent(job[1])) : showHome(main);
  const target = location.hash && document.getElementById(location.hash.slice(1));
  if (target) target.scrollIntoView();
  else window.scrollTo(0, 0);
}

export function navigate(path) {
  history.pushState(null, '', path);
  route();
}

document.addEventListener('click', (e) => {
  const a = e.target.closest('a[data-link]');
  if (!a || e.defaultPrevented || e.button !== 0 || e.metaKey || e.ctrlKey || e.shiftKey || e.altKey) return;
  const url = new URL(a.href);
  if (url.origin !== location.origin) return;
  e.preventDefault();
  if (url.pathname === location.pathname && url.hash && document.getElementById(url.hash.slice(1))) {
    history.pushState(null, '', url.pathname + url.hash);
    document.getElementById(url.hash.slice(1)).scrollIntoView();
    return;
  }
  navigate(url.pathname + url.hash);
});
window.addEventListener('popstate', () => { if (location.pathname !== shownPath) route(); });
window.addEventListener('freefree:navigate', (e) => navigate(e.detail));

let reauth = null;          // a burst of 401s (a revoked key) signs in once
window.addEventListener('freefree:unauthorized', () => {
  clearTimeout(reauth);
  reauth = setTimeout(route, 50);
});

route();
