// The API token (contract 3d): read once from the URL fragment `#token=...`,
// kept in sessionStorage for the tab's session, and never put in a URL that
// is sent or logged. Whoever shows the page registers `setAsker`, which asks
// the user for a token when there is none or the API answered 401.

const KEY = 'snell.token';

let asker = null;
let asking = null; // one question at a time, however many requests wait for it

function storage() {
  try {
    return globalThis.sessionStorage ?? null;
  } catch {
    return null; // storage disabled: the token lives as long as the page
  }
}

let memory = '';

export function token() {
  return storage()?.getItem(KEY) ?? memory;
}

export function setToken(value) {
  memory = value ?? '';
  const s = storage();
  if (!s) return;
  if (memory) s.setItem(KEY, memory);
  else s.removeItem(KEY);
}

/**
 * The fragment's parameters (`#job=ID&token=T`, or the older `#job=ID`) as a
 * Map; `token` is taken out, stored, and the rest written back with
 * history.replaceState, so the token leaves the address bar and the history.
 */
export function takeFragment(loc = globalThis.location, history = globalThis.history) {
  const params = parseFragment(loc.hash);
  if (params.has('token')) {
    setToken(params.get('token'));
    params.delete('token');
    const rest = formatFragment(params);
    history.replaceState(history.state, '', `${loc.pathname}${loc.search}${rest}`);
  }
  return params;
}

export function parseFragment(hash) {
  return new Map(new URLSearchParams(String(hash ?? '').replace(/^#/, '')));
}

export function formatFragment(params) {
  const s = new URLSearchParams([...params]).toString();
  return s ? `#${s}` : '';
}

/** Headers that authenticate a request (none without a token). */
export function authHeaders(headers = {}) {
  const t = token();
  return t ? { ...headers, Authorization: `Bearer ${t}` } : { ...headers };
}

/** asker(reason) resolves to the new token ('' to go on without), or rejects when the user gives up. */
export function setAsker(fn) {
  asker = fn;
}

/** Ask for a token (once, however many callers ask at the same time). */
export function askToken(reason) {
  if (!asker) return Promise.reject(new Error(reason));
  if (!asking) {
    asking = Promise.resolve(asker(reason)).then(
      (t) => {
        asking = null;
        setToken(t);
        return t;
      },
      (err) => {
        asking = null;
        throw err;
      },
    );
  }
  return asking;
}
