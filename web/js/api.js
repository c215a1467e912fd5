// The one module that knows the service's URLs. Every call sends the token
// (auth.js), returns parsed JSON or an ArrayBuffer, or throws an ApiError
// carrying the API's field path. A 401 asks for a token and tries again.
import { authHeaders, askToken } from './auth.js';
import { EventStreamParser, readEventStream } from './sse.js';

const API_ROOT = 'api/v1/';

/** Absolute URL of an API path, relative to the page (works under a prefix). */
export function apiUrl(path, base = globalThis.document?.baseURI ?? 'http://127.0.0.1/') {
  return new URL(API_ROOT + path, base).href;
}

const enc = encodeURIComponent;

export const urls = Object.freeze({
  openapi: (base = globalThis.document?.baseURI ?? 'http://127.0.0.1/') => new URL('openapi.json', base).href,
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

async function errorOf(res) {
  const text = await res.text();
  let body = text;
  try {
    body = JSON.parse(text);
  } catch {
    /* not JSON: keep the text */
  }
  return parseErrorBody(res.status, body || `HTTP ${res.status} ${res.statusText}`);
}

// Writes carry this header too: no cross-site page can add it without a
// preflight, which is the service's CSRF check when it runs without tokens.
const WRITE_HEADERS = { 'X-Snell-Request': '1' };

// A read that fails without an answer (a network change, a restarting
// coordinator) is tried again after these pauses; a write is not.
const READ_RETRY_MS = [200, 500, 1000];

/** fetch with the token; on 401, ask for a token and try again until the user gives up. */
export async function authorizedFetch(url, init = {}) {
  const write = init.method && init.method !== 'GET' && init.method !== 'HEAD';
  let failures = 0;
  for (;;) {
    let res;
    try {
      res = await fetch(url, { ...init, headers: authHeaders(write ? { ...WRITE_HEADERS, ...init.headers } : init.headers) });
    } catch (err) {
      if (err?.name === 'AbortError') throw err;
      if (!write && failures < READ_RETRY_MS.length && !init.signal?.aborted) {
        await new Promise((r) => setTimeout(r, READ_RETRY_MS[failures++]));
        continue;
      }
      throw new ApiError(0, '', `cannot reach the service (${err.message})`);
    }
    if (res.status !== 401) return res;
    const err = await errorOf(res);
    try {
      await askToken(err.message);
    } catch {
      throw err;
    }
  }
}

async function request(url, init = {}, as = 'json') {
  const res = await authorizedFetch(url, init);
  if (!res.ok) throw await errorOf(res);
  if (as === 'buffer') return res.arrayBuffer();
  if (as === 'blob') return res.blob();
  if (res.status === 204) return null;
  return res.json();
}

export const getOpenApi = () => request(urls.openapi());
export const getParams = () => request(urls.params());
export const listExamples = () => request(urls.examples());
export const getExample = (name) => request(urls.example(name));
export const listJobs = () => request(urls.jobs());
export const getJob = (id) => request(urls.job(id));
export const cancelJob = (id) => request(urls.job(id), { method: 'DELETE' });
export const getHistory = (id, name) => request(urls.history(id, name));
export const listWorkers = () => request(urls.workers());
export const fetchRenderExr = (id, name, signal) => request(urls.renderExr(id, name), { signal }, 'buffer');
export const fetchRenderBlob = (id, name) => request(urls.renderExr(id, name), {}, 'blob');
export const fetchTileExr = (id, name, index, signal) => request(urls.tileExr(id, name, index), { signal }, 'buffer');

/**
 * Submit a job. body: {scene, renders, tile_size, seed, name}. With mesh files
 * it goes as multipart: a `job` part with the JSON text, and one file part per
 * mesh, each named by the path the scene gives it (upload.js matches them).
 * files: [{name, blob}].
 */
export function submitJob(body, files = []) {
  if (!files.length) {
    return request(urls.jobs(), {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body),
    });
  }
  const form = new FormData();
  form.append('job', JSON.stringify(body));
  for (const f of files) form.append('files', f.blob, f.name);
  return request(urls.jobs(), { method: 'POST', body: form });
}

const RETRY_MS = [500, 1000, 2000, 5000, 10000];

/**
 * Follow a job's event stream (fetch streaming, with the token). handlers:
 * {tile, status, end, open(reconnected), error(err)}. After a drop it
 * reconnects with Last-Event-ID, backing off; `open` after a drop lets the
 * caller fetch what it missed. Returns a function that closes the stream.
 */
export function followEvents(id, handlers) {
  const controller = new AbortController();
  let lastId = '';
  let ended = false;
  const dispatch = (ev) => {
    lastId = ev.id || lastId;
    let data = null;
    try {
      data = JSON.parse(ev.data);
    } catch {
      /* keep null */
    }
    if (ev.type === 'end') {
      ended = true;
      controller.abort();
    }
    handlers[ev.type]?.(data);
  };
  (async () => {
    let failures = 0;
    let connected = false;
    while (!ended && !controller.signal.aborted) {
      try {
        const headers = { Accept: 'text/event-stream' };
        if (lastId) headers['Last-Event-ID'] = lastId;
        const res = await authorizedFetch(urls.events(id), { headers, signal: controller.signal, cache: 'no-store' });
        if (!res.ok) {
          const err = await errorOf(res);
          if (res.status >= 400 && res.status < 500) {
            handlers.error?.(err, true);
            return; // the job is gone or not ours: retrying cannot help
          }
          throw err;
        }
        handlers.open?.(connected);
        connected = true;
        failures = 0;
        await readEventStream(res, new EventStreamParser(dispatch));
      } catch (err) {
        if (controller.signal.aborted) return;
        handlers.error?.(err, false);
      }
      if (ended || controller.signal.aborted) return;
      await new Promise((r) => setTimeout(r, RETRY_MS[Math.min(failures++, RETRY_MS.length - 1)]));
    }
  })();
  return () => controller.abort();
}
