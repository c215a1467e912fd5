// The job list: the newest jobs first, each with its label, size, owner (for
// an admin), per-render progress and a cancel button. Entries are updated in
// place, never replaced: status events arrive many times a second, and a
// button swapped out between mouse-down and mouse-up loses the click.
import * as api from '../api.js';
import { isFinal } from '../status.js';
import { formatSeconds, formatEstimate } from '../format.js';
import { $, el, showError } from './dom.js';
import { state } from './state.js';

let hooks = { open: () => {}, cancel: () => {} };
let timer = null;

function progressText(r) {
  const passes = r.passes_total ? `${r.passes_done}/${r.passes_total}` : `${r.passes_done}`;
  return `${r.name}: ${r.status} · pass ${passes} · ${r.samples ?? 0} samples · ${formatSeconds(r.elapsed_s)} · err ${formatEstimate(r)}`;
}

function fraction(r) {
  if (isFinal(r.status) && (!r.passes_total || r.passes_done >= r.passes_total)) return 1;
  if (!r.passes_total) return 0;
  const inPass = r.tiles_per_pass ? (r.tiles_done_current_pass ?? 0) / r.tiles_per_pass : 0;
  return Math.min(1, (r.passes_done + inPass) / r.passes_total);
}

export function titleOf(job) {
  return [job.name || null, job.id.slice(0, 8), `${job.width}×${job.height}`].filter(Boolean).join(' · ');
}

function renderJobItem(job) {
  const li = el('li', { class: 'job', dataset: { jobId: job.id } });
  const title = el('button', { type: 'button', class: 'job-open' },
    el('span', { class: 'job-name' }, job.name || '(unnamed)'), ` · ${job.id.slice(0, 8)} · ${job.width}×${job.height}`);
  title.addEventListener('click', () => hooks.open(job.id));
  li.append(el('div', { class: 'job-line' }, title, el('span', { class: 'job-owner' }), el('span', { class: 'status' })));
  for (const r of job.renders ?? []) {
    li.append(el('div', { class: 'job-render', dataset: { render: r.name } }, el('progress', { max: 1 }), el('span')));
  }
  li.append(el('div', { class: 'form-error', hidden: true }));
  const cancel = el('button', { type: 'button', class: 'job-cancel' }, 'cancel');
  cancel.addEventListener('click', () => hooks.cancel(job.id));
  li.append(cancel);
  updateJobItem(li, job);
  return li;
}

export function updateJobItem(li, job) {
  li.dataset.status = job.status;
  li.classList.toggle('open', job.id === state.job?.id);
  const owner = li.querySelector('.job-owner');
  owner.textContent = state.admin && job.owner ? job.owner : '';
  owner.hidden = !owner.textContent;
  const status = li.querySelector('.status');
  status.className = `status s-${job.status}`;
  status.textContent = job.status;
  for (const r of job.renders ?? []) {
    const row = li.querySelector(`.job-render[data-render="${CSS.escape(r.name)}"]`);
    if (!row) continue;
    row.querySelector('progress').value = fraction(r);
    row.querySelector('span').textContent = progressText(r);
  }
  const error = li.querySelector('.form-error');
  error.hidden = !job.error;
  error.textContent = job.error ? `${job.error.field ? `${job.error.field}: ` : ''}${job.error.message}` : '';
  li.querySelector('.job-cancel').hidden = isFinal(job.status);
}

/** Update the open job's entry from its own stream. */
export function updateListEntry(job) {
  const li = document.querySelector(`#jobs li[data-job-id="${CSS.escape(job.id)}"]`);
  if (li) updateJobItem(li, job);
}

/** Fetch the list; returns the jobs, newest first. */
export async function refreshJobs() {
  try {
    const { jobs } = await api.listJobs();
    jobs.sort((a, b) => b.created_at - a.created_at);
    const list = $('#jobs');
    const existing = new Map([...list.children].map((li) => [li.dataset.jobId, li]));
    const items = jobs.map((job) => {
      const li = existing.get(job.id);
      if (!li) return renderJobItem(job);
      updateJobItem(li, job);
      return li;
    });
    // Reorder only when the order changed, so entries under the pointer stay put.
    const current = [...list.children];
    if (items.length !== current.length || items.some((li, i) => li !== current[i])) list.replaceChildren(...items);
    // Refresh slowly while some job still runs; the open job follows its stream.
    clearTimeout(timer);
    if (jobs.some((j) => !isFinal(j.status))) timer = setTimeout(refreshJobs, 3000);
    return jobs;
  } catch (err) {
    showError(err);
    return [];
  }
}

export function initJobList({ open, cancel }) {
  hooks = { open, cancel };
}
