// The one module that knows the service's URLs. Every call returns parsed JSON
// or an ArrayBuffer, or throws an ApiError carrying the API's field path.

const API_ROOT = 'api/v1/';

/** Absolute URL of an API path, relative to the page (works under a prefix). */
export function apiUrl(path, base = globalThis.document?.baseURI ?? 'http://127.0.0.1/') {
  return new URL(API_ROOT + path, base).href;
}

const enc = encodeURIComponent;

export const urls = Object.freeze({
  params: () => apiUrl('params'),
  examples: () => apiUrl('scenes/examples'),
  example: (name) => apiUrl(`scenes/examples/${enc(name)}`),
  jobs: () => apiUrl('jobs'),
  job: (id) => apiUrl(`jobs/${enc(id)}`),
  events: (id) => apiUrl(`jobs/${enc(id)}/events`),
  renderExr: (id, name) => apiUrl(`jobs/${enc(id)}/renders/${enc(name)}.exr`),
  tileExr: (id, name, index) => apiUrl(`jobs/${enc(id)}/renders/${enc(name)}/tiles/${index}.exr`),
  history: (id, name) => apiUrl(`jobs/${enc(id)}/renders/${enc(name)}/history`),
  workers: () => apiUrl('workers'),
});

/** An error the API answered with: its field path (may be empty) and message. */
export class ApiError extends Error {
  constructor(status, field, message) {
    super(field ? `${field}: ${message}` : message);
    this.name = 'ApiError';
    this.status = status;
    this.field = field;
    this.detail = message;
  }
}

/**
 * The field and message of an error body. The service answers
 * {"detail": {"field", "message"}}; FastAPI's own errors are a string or a
 * list of {loc, msg}, which are shown as faithfully.
 */
export function parseErrorBody(status, body) {
  const detail = body && typeof body === 'object' && 'detail' in body ? body.detail : body;
  if (detail && typeof detail === 'object' && !Array.isArray(detail) && 'message' in detail) {
    return new ApiError(status, detail.field ?? '', String(detail.message));
  }
  if (Array.isArray(detail) && detail.length) {
    const first = detail[0];
    const loc = Array.isArray(first.loc) ? first.loc.filter((p) => p !== 'body') : [];
    const field = loc.map((p, i) => (typeof p === 'number' ? `[${p}]` : (i ? '.' : '') + p)).join('');
    return new ApiError(status, field, String(first.msg ?? JSON.stringify(first)));
  }
  if (typeof detail === 'string' && detail) return new ApiError(status, '', detail);
  return new ApiError(status, '', `HTTP ${status}`);
}

async function request(url, init = {}, as = 'json') {
  let res;
  try {
    res = await fetch(url, init);
  } catch (err) {
    throw new ApiError(0, '', `cannot reach the service (${err.message})`);
  }
  if (!res.ok) {
    const text = await res.text();
    let body = text;
    try {
      body = JSON.parse(text);
    } catch {
      /* not JSON: keep the text */
    }
    throw parseErrorBody(res.status, body || `HTTP ${res.status} ${res.statusText}`);
  }
  if (as === 'buffer') return res.arrayBuffer();
  if (res.status === 204) return null;
  return res.json();
}

export const getParams = () => request(urls.params());
export const listExamples = () => request(urls.examples());
export const getExample = (name) => request(urls.example(name));
export const listJobs = () => request(urls.jobs());
export const getJob = (id) => request(urls.job(id));
export const cancelJob = (id) => request(urls.job(id), { method: 'DELETE' });
export const getHistory = (id, name) => request(urls.history(id, name));
export const listWorkers = () => request(urls.workers());
export const fetchRenderExr = (id, name, signal) => request(urls.renderExr(id, name), { signal }, 'buffer');
export const fetchTileExr = (id, name, index, signal) => request(urls.tileExr(id, name, index), { signal }, 'buffer');

/**
 * Submit a job. body: {scene, renders, tile_size, seed}. With mesh files it
 * goes as multipart: a `job` part with the JSON text, and one file part per
 * mesh, named by the file's name.
 */
export function submitJob(body, meshFiles = []) {
  if (!meshFiles.length) {
    return request(urls.jobs(), {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body),
    });
  }
  const form = new FormData();
  form.append('job', JSON.stringify(body));
  for (const f of meshFiles) form.append('files', f, f.name);
  return request(urls.jobs(), { method: 'POST', body: form });
}

/**
 * Follow a job's event stream. handlers: {tile, status, end, open, error}.
 * The browser reconnects by itself after a drop; `open` after a drop lets the
 * caller fetch what it missed. Returns a function that closes the stream.
 */
export function followEvents(id, handlers) {
  const es = new EventSource(urls.events(id));
  let dropped = false;
  const parse = (e) => {
    try {
      return JSON.parse(e.data);
    } catch {
      return null;
    }
  };
  es.addEventListener('open', () => {
    handlers.open?.(dropped);
    dropped = false;
  });
  es.addEventListener('tile', (e) => handlers.tile?.(parse(e)));
  es.addEventListener('status', (e) => handlers.status?.(parse(e)));
  es.addEventListener('end', (e) => {
    es.close();
    handlers.end?.(parse(e));
  });
  es.addEventListener('error', () => {
    dropped = true;
    handlers.error?.(es.readyState === EventSource.CLOSED);
  });
  return () => es.close();
}
