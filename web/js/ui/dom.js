// Small DOM helpers the views share, and the page's error banner.
import { ApiError } from '../api.js';

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];

/** An element with attributes ({class, dataset, property: non-string value}) and children. */
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'dataset') Object.assign(e.dataset, v);
    else if (k in e && typeof v !== 'string') e[k] = v;
    else e.setAttribute(k, v);
  }
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
}

/** The page's banner: an API error as the service worded it (field: message). */
export function showError(err) {
  const text = $('#error-text');
  text.textContent = err instanceof ApiError ? err.message : `Error: ${err?.message ?? err}`;
  text.dataset.field = err?.field ?? '';
  text.dataset.message = err?.detail ?? err?.message ?? String(err);
  $('#error-banner').hidden = false;
}

/** Whether a key event is typing into a control, not a shortcut. */
export function typing(e) {
  const t = e.target;
  return t instanceof HTMLElement && (t.isContentEditable || ['INPUT', 'SELECT', 'TEXTAREA'].includes(t.tagName))
    && !(t instanceof HTMLInputElement && ['radio', 'checkbox', 'range', 'button'].includes(t.type));
}
