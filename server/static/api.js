// Talking to the map service: JSON requests with the optional API key,
// problem+json errors turned into plain sentences, the upload (XHR, for its
// progress events) and following a job (SSE over fetch, polling as fallback).

const KEY_STORAGE = 'orchard.apiKey';

/** The stored API key, or ''. */
export function apiKey() {
  try { return localStorage.getItem(KEY_STORAGE) || ''; } catch { return ''; }
}

/** Stores (or, when empty, forgets) the API key. */
export function setApiKey(key) {
  try {
    if (key) localStorage.setItem(KEY_STORAGE, key); else localStorage.removeItem(KEY_STORAGE);
  } catch { /* private mode: the key lasts for this page only */ }
  sessionKey = key;
}

let sessionKey = apiKey();

function authHeaders(extra = {}) {
  const headers = { ...extra };
  if (sessionKey) headers.Authorization = `Bearer ${sessionKey}`;
  return headers;
}

/** An API error with the server's own explanation in `message`. */
export class ApiError extends Error {
  constructor(status, detail, title) {
    super(explain(status, detail, title));
    this.status = status;
    this.detail = detail;
  }
}

/** A sentence for a failed request: the problem's detail, with a hint for auth errors. */
function explain(status, detail, title) {
  const text = detail || title || `The service answered ${status}.`;
  if (status === 401) return `${sentence(text)} Enter an API key at the top right.`;
  if (status === 403) return `${sentence(text)} This key may not do that.`;
  if (status === 429) return 'Too many requests: wait a moment and try again.';
  if (status === 0) return 'The service cannot be reached. Is `orchard serve` running?';
  return sentence(text);
}

function sentence(text) {
  const t = String(text).trim();
  if (!t) return t;
  const first = t[0].toUpperCase() + t.slice(1);
  return /[.!?]$/.test(first) ? first : `${first}.`;
}

async function errorFrom(response) {
  let detail = '';
  let title = response.statusText;
  try {
    const body = await response.json();
    detail = body.detail || '';
    title = body.title || title;
  } catch { /* not JSON */ }
  return new ApiError(response.status, detail, title);
}

/**
 * A JSON request to the API. Resolves to the parsed body (or null for 204);
 * rejects with an ApiError.
 */
export async function request(method, path, body) {
  const init = { method, headers: authHeaders({ Accept: 'application/json' }) };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch {
    throw new ApiError(0, '');
  }
  if (!response.ok) throw await errorFrom(response);
  if (response.status === 204) return null;
  return response.json();
}

/** GET a JSON document. */
export const get = (path) => request('GET', path);

/**
 * Uploads a file as the raw body of POST /v1/maps?name=…, calling
 * `onProgress(fraction)` as bytes go out. Resolves to the UploadAccepted body.
 */
export function upload(file, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open('POST', `/v1/maps?name=${encodeURIComponent(file.name)}`);
    for (const [k, v] of Object.entries(authHeaders({ Accept: 'application/json' }))) xhr.setRequestHeader(k, v);
    xhr.setRequestHeader('Content-Type', 'application/octet-stream');
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
    xhr.onerror = () => reject(new ApiError(0, ''));
    xhr.onload = () => {
      let body = null;
      try { body = JSON.parse(xhr.responseText); } catch { /* not JSON */ }
      if (xhr.status >= 200 && xhr.status < 300 && body) {
        onProgress(1);
        resolve(body);
      } else {
        reject(new ApiError(xhr.status, body && body.detail, body && body.title));
      }
    };
    xhr.send(file);
  });
}

const ENDED = new Set(['succeeded', 'failed', 'cancelled']);

/** Whether a job state is final. */
export const jobEnded = (job) => ENDED.has(job.state);

/**
 * Follows a job until it ends, calling `onUpdate(job)` on every change.
 * Reads GET /v1/jobs/{id}/events (fetch, so the API key header goes along);
 * when the stream fails, polls GET /v1/jobs/{id}. Resolves to the final job.
 */
export async function watchJob(id, onUpdate) {
  try {
    const last = await streamJob(id, onUpdate);
    if (last && jobEnded(last)) return last;
  } catch (err) {
    if (err instanceof ApiError && err.status !== 0) throw err;
  }
  return pollJob(id, onUpdate);
}

async function streamJob(id, onUpdate) {
  const response = await fetch(`/v1/jobs/${encodeURIComponent(id)}/events`, {
    headers: authHeaders({ Accept: 'text/event-stream' }),
  });
  if (!response.ok) throw await errorFrom(response);
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  let last = null;
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return last;
    buffer += value.replace(/\r\n/g, '\n');
    let end;
    while ((end = buffer.indexOf('\n\n')) >= 0) {
      const block = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      const data = block.split('\n').filter((l) => l.startsWith('data:')).map((l) => l.slice(5).trimStart()).join('\n');
      if (!data) continue;
      try { last = JSON.parse(data); } catch { continue; }
      onUpdate(last);
      if (jobEnded(last)) {
        reader.cancel().catch(() => {});
        return last;
      }
    }
  }
}

async function pollJob(id, onUpdate) {
  for (;;) {
    const job = await get(`/v1/jobs/${encodeURIComponent(id)}`);
    onUpdate(job);
    if (jobEnded(job)) return job;
    await new Promise((r) => setTimeout(r, 500));
  }
}
