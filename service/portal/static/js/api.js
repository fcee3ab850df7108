// The API client: the key kept in session storage and sent as "Authorization: Bearer", JSON errors
// ({code, message}) as ApiError, downloads through fetch (a plain link could not send the key), and uploads
// through XMLHttpRequest (the one browser API that reports upload progress).

import { h } from './dom.js';

const KEY = 'freefree.apiKey';

export const apiKey = {
  get: () => sessionStorage.getItem(KEY),
  set: (key) => sessionStorage.setItem(KEY, key),
  clear: () => sessionStorage.removeItem(KEY),
};

export class ApiError extends Error {
  constructor(status, body) {
    super(body?.message || `HTTP ${status}`);
    this.status = status;
    this.code = body?.code || `http_${status}`;
    this.body = body || {};
  }
}

export function authHeaders(extra = {}) {
  const key = apiKey.get();
  return key ? { ...extra, Authorization: `Bearer ${key}` } : { ...extra };
}

function unauthorized(status) {
  if (status === 401) window.dispatchEvent(new CustomEvent('freefree:unauthorized'));
}

export async function errorOf(res) {
  unauthorized(res.status);
  let body = null;
  try {
    body = await res.json();
  } catch {
    body = { message: `${res.status} ${res.statusText}` };
  }
  return new ApiError(res.status, body);
}

async function send(path, init) {
  try {
    return await fetch(path, init);
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError(0, { code: 'network', message: `the service did not answer (${e.message})` });
  }
}

/** A JSON request; the parsed answer, or an ApiError. */
export async function api(path, { method = 'GET', json, headers = {}, signal } = {}) {
  const init = { method, headers: authHeaders(headers), signal, cache: 'no-store' };
  if (json !== undefined) {
    init.body = JSON.stringify(json);
    init.headers['Content-Type'] = 'application/json';
  }
  const res = await send(path, init);
  if (!res.ok) throw await errorOf(res);
  if (res.status === 204) return null;
  return (res.headers.get('content-type') || '').includes('json') ? res.json() : res.text();
}

/** Fetch a file with the key and hand it to the browser as a download. */
export async function download(path, fallbackName) {
  const res = await send(path, { headers: authHeaders(), cache: 'no-store' });
  if (!res.ok) throw await errorOf(res);
  const blob = await res.blob();
  const named = /filename="([^"]+)"/.exec(res.headers.get('content-disposition') || '');
  const url = URL.createObjectURL(blob);
  const a = h('a', { href: url, download: named ? named[1] : fallbackName, hidden: true });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

/** POST /v1/matrices with one file; resolves with the answer's matrices, rejects with an ApiError. */
export function upload(file, { onProgress } = {}) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open('POST', '/v1/matrices');
    for (const [k, v] of Object.entries(authHeaders())) xhr.setRequestHeader(k, v);
    xhr.responseType = 'json';
    xhr.upload.onprogress = (e) => { if (e.lengthComputable && onProgress) onProgress(e.loaded / e.total); };
    xhr.onload = () => {
      const body = xhr.response;
      if (xhr.status === 201) resolve(body.matrices);
      else {
        unauthorized(xhr.status);
        reject(new ApiError(xhr.status, body || { message: `${xhr.status} ${xhr.statusText}` }));
      }
    };
    xhr.onerror = () => reject(new ApiError(0, { code: 'network', message: 'the upload was interrupted' }));
    const form = new FormData();
    form.append('file', file, file.name);
    xhr.send(form);
  });
}

export const jobPath = (id, rest = '') => `/v1/jobs/${encodeURIComponent(id)}${rest}`;
