// The open job: its event stream (api.js), the tile feed (tiles.js), the
// images (images.js), the progress table, the downloads, the chart
// (chart.js) and the external reference with the error measured against it.
import * as api from '../api.js';
import { JobImages } from '../images.js';
import { TileFeed } from '../tiles.js';
import { RenderProgress } from '../progress.js';
import { relMse } from '../metrics.js';
import { isFinal } from '../status.js';
import { formatSeconds, formatError, formatEstimate } from '../format.js';
import { $, el, showError } from './dom.js';
import { state } from './state.js';
import { fillPickers, applyControls, needsExtras, refreshReadout } from './controls.js';
import { updateListEntry, refreshJobs, titleOf } from './jobs.js';

const MEASURE_MS = 500; // the measured error is recomputed at most this often while tiles arrive

export function closeJob() {
  state.stopEvents?.();
  state.stopEvents = null;
  state.feed?.close();
  state.feed = null;
  state.job = null;
  state.images = null;
  state.progress = new Map();
  state.viewer.setImages(null);
}

function loadHistory(job, seq) {
  for (const r of job.renders) {
    api.getHistory(job.id, r.name).then((h) => seq === state.openSeq && state.chart.setHistory(r.name, h.points ?? []), () => {});
  }
}

export async function openJob(id) {
  const seq = ++state.openSeq;
  closeJob();
  const view = $('#job-view');
  view.dataset.jobId = id;
  view.dataset.synced = 'false';
  view.dataset.status = '';
  // Nothing of the job shown before stays while this one loads.
  $('#job-title').textContent = `${id.slice(0, 8)} · loading…`;
  $('#job-title').title = '';
  $('#progress tbody').replaceChildren();
  $('#progress').dataset.jobId = '';
  $('#downloads').replaceChildren();
  $('#downloads').dataset.job = '';
  $('#job-status').textContent = '';
  let job;
  try {
    job = await api.getJob(id);
  } catch (err) {
    if (seq === state.openSeq) showError(err);
    return;
  }
  if (seq !== state.openSeq) return;
  state.job = job;
  state.images = new JobImages(job);
  state.progress = new Map(job.renders.map((r) => [r.name, new RenderProgress(job, r)]));
  $('#empty-view').hidden = true;
  $('#job-body').hidden = false;
  $('#job-title').textContent = titleOf(job);
  $('#job-title').title = job.id;
  $('#reference-file').value = '';
  showReferenceInfo();
  state.viewer.setImages(state.images);
  fillPickers();
  applyControls();
  state.chart.reset(job.renders.map((r) => r.name));
  loadHistory(job, seq);
  const feed = new TileFeed({
    images: state.images,
    fetchTile: (render, index, signal) => api.fetchTileExr(job.id, render, index, signal),
    fetchFull: (render, signal) => api.fetchRenderExr(job.id, render, signal),
    decode: (buffer) => state.decoder.decode(buffer, { extras: needsExtras() }),
    onApplied: () => {
      state.viewer.invalidate();
      scheduleMeasure();
    },
    onError: (err) => console.warn('tile fetch:', err.message),
  });
  state.feed = feed;
  updateJob(job);
  if (job.renders.some((r) => r.passes_done > 0 || r.tiles_done_current_pass > 0)) feed.refresh();
  if (isFinal(job.status)) {
    markSynced(seq);
    return;
  }
  state.stopEvents = api.followEvents(job.id, {
    open: (reconnected) => reconnected && feed.refresh(),
    tile: (ev) => ev && seq === state.openSeq && onTile(ev),
    status: (j) => j && seq === state.openSeq && updateJob(j),
    end: async () => {
      if (seq !== state.openSeq) return;
      try {
        updateJob(await api.getJob(job.id));
      } catch (err) {
        showError(err);
      }
      loadHistory(job, seq);
      feed.refresh();
      markSynced(seq);
      refreshJobs();
    },
    error: (err, final) => final && showError(err),
  });
}

function onTile(ev) {
  state.feed.announce(ev);
  const progress = state.progress.get(ev.render);
  progress?.tile(ev);
  const r = state.job?.renders.find((x) => x.name === ev.render);
  if (r && ev.elapsed_s !== undefined) {
    // Elapsed time and the estimate are the render's; samples are the tile's.
    r.elapsed_s = ev.elapsed_s;
    if (ev.rel_error !== undefined && ev.rel_error !== null) {
      r.rel_error = ev.rel_error;
      r.rel_error_interval = ev.rel_error_interval ?? null;
    }
  }
  state.chart.add(ev.render, { elapsed_s: ev.elapsed_s, rel_error: ev.rel_error, samples: progress?.view.samples });
  scheduleDetails();
}

async function markSynced(seq) {
  const feed = state.feed;
  if (!feed) return;
  await feed.idle();
  if (seq !== state.openSeq) return;
  measureNow();
  // One more frame so that the canvases show what the images hold.
  await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  if (seq !== state.openSeq) return;
  $('#job-view').dataset.synced = 'true';
  refreshReadout();
}

// Status and tile events can come once per tile: the job's state is kept at
// once, and the DOM that shows it is redrawn at most five times a second.
let detailsPending = false;
function scheduleDetails() {
  if (detailsPending) return;
  detailsPending = true;
  setTimeout(() => {
    detailsPending = false;
    if (state.job) renderJobDetails(state.job);
  }, 200);
}

function updateJob(job) {
  if (!job || job.id !== state.job?.id) return;
  state.job = job;
  for (const r of job.renders) state.progress.get(r.name)?.status(r);
  $('#job-view').dataset.status = job.status;
  if (isFinal(job.status)) renderJobDetails(job);
  else scheduleDetails();
}

function renderJobDetails(job) {
  $('#job-status').textContent = job.status;
  $('#job-status').className = `status s-${job.status}`;
  const errBox = $('#job-error');
  errBox.hidden = !job.error;
  errBox.textContent = job.error ? `${job.error.field ? `${job.error.field}: ` : ''}${job.error.message}` : '';
  errBox.dataset.field = job.error?.field ?? '';
  $('#cancel-job').hidden = isFinal(job.status);
  renderDownloads(job);
  renderProgress(job);
  for (const r of job.renders) {
    state.viewer.setNote(r.name, `${r.status}, no tiles yet`);
  }
  updateListEntry(job);
}

function renderDownloads(job) {
  const box = $('#downloads');
  if (box.dataset.job === job.id) return;
  box.dataset.job = job.id;
  // A link cannot send the token: fetch the EXR, then save it from a blob: URL.
  box.replaceChildren(...job.renders.map((r) => {
    const b = el('button', { type: 'button', class: 'download', dataset: { render: r.name } }, `${r.name}.exr`);
    b.addEventListener('click', async () => {
      try {
        const url = URL.createObjectURL(await api.fetchRenderBlob(job.id, r.name));
        const a = el('a', { href: url, download: `${job.id}-${r.name}.exr` });
        document.body.append(a);
        a.click();
        a.remove();
        setTimeout(() => URL.revokeObjectURL(url), 10_000);
      } catch (err) {
        showError(err);
      }
    });
    return b;
  }));
}

function renderProgress(job) {
  $('#progress').dataset.jobId = job.id;
  $('#progress tbody').replaceChildren(...job.renders.map((r) => {
    const v = state.progress.get(r.name)?.view ?? r;
    const samples = Number.isInteger(v.samples) ? String(v.samples) : v.samples.toFixed(1);
    return el('tr', {
      dataset: { render: r.name, status: r.status, passesDone: String(v.passes_done), tilesDone: String(v.tiles_done_current_pass),
        tilesPerPass: String(r.tiles_per_pass), samples: String(v.samples),
        relError: r.rel_error === null || r.rel_error === undefined ? '' : String(r.rel_error),
        relErrorInterval: JSON.stringify(r.rel_error_interval ?? null), errorKind: r.error_kind ?? '' },
    },
    el('td', {}, r.name), el('td', {}, r.integrator), el('td', {}, r.status),
    el('td', {}, r.passes_total ? `${v.passes_done}/${r.passes_total}` : String(v.passes_done)),
    el('td', {}, r.tiles_per_pass && !(v.passes_done >= r.passes_total) ? `${v.tiles_done_current_pass}/${r.tiles_per_pass} tiles` : '–'),
    el('td', {}, samples), el('td', {}, formatSeconds(r.elapsed_s)), el('td', {}, formatEstimate(r)));
  }));
}

export async function cancelJob(id) {
  try {
    await api.cancelJob(id);
  } catch (err) {
    showError(err);
  }
  refreshJobs();
  if (state.job?.id === id) updateJob(await api.getJob(id).catch(() => state.job));
}

// --- the external reference and the measured error ---------------------------------------

let measureTimer = null;

function scheduleMeasure() {
  if (!state.images?.reference || measureTimer) return;
  measureTimer = setTimeout(() => {
    measureTimer = null;
    measureNow();
  }, MEASURE_MS);
}

/**
 * Every complete render against the reference: its relMSE, and the relative
 * error sqrt(relMSE), the unit of the service's rel_error, as a chart point.
 */
export function measureNow() {
  const images = state.images;
  const ref = images?.reference?.image;
  if (!ref || !state.job) return;
  const mse = {};
  const err = {};
  for (const r of state.job.renders) {
    const img = images.get(r.name);
    if (!img.tileStamps.every((s) => s >= 0)) continue; // part of the image has no data yet
    mse[r.name] = relMse(img.rgb, ref.rgb);
    err[r.name] = Math.sqrt(mse[r.name]);
    const samples = state.progress.get(r.name)?.view.samples ?? r.samples;
    state.chart.addMeasured(r.name, { elapsed_s: r.elapsed_s, samples, measured: err[r.name] });
  }
  $('#reference-info').dataset.relMse = JSON.stringify(mse);
  $('#reference-info').dataset.relError = JSON.stringify(err);
}

function showReferenceInfo(error) {
  const info = $('#reference-info');
  const ref = state.images?.reference;
  info.dataset.name = ref?.label ?? '';
  info.dataset.relMse = '{}';
  info.dataset.relError = '{}';
  info.classList.toggle('form-error', Boolean(error));
  info.textContent = error ?? (ref ? `reference: ${ref.label}` : 'none: the difference view compares renders');
  $('#reference-clear').hidden = !ref;
}

async function loadReference(file) {
  if (!file || !state.images) return;
  const images = state.images;
  try {
    const update = await state.decoder.decode(await file.arrayBuffer());
    if (images !== state.images) return;
    const name = images.setReference(update, file.name);
    state.viewer.syncLayers();
    fillPickers({ ref: name });
    applyControls();
    state.chart.clearMeasured();
    showReferenceInfo();
    measureNow();
  } catch (err) {
    showReferenceInfo(`${file.name}: ${err.message}`);
  }
}

function clearReference() {
  state.images?.clearReference();
  state.viewer.syncLayers();
  fillPickers();
  applyControls();
  state.chart.clearMeasured();
  $('#reference-file').value = '';
  showReferenceInfo();
}

export function initJobView() {
  $('#cancel-job').addEventListener('click', () => state.job && cancelJob(state.job.id));
  $('#reference-file').addEventListener('change', (e) => loadReference(e.target.files[0]));
  $('#reference-clear').addEventListener('click', clearReference);
}
