// The page: the job form, the job list, and the job view that ties the event
// stream (api.js), the tile feed (tiles.js), the images (images.js), the
// drawing (draw.js) and the chart (chart.js) together.
import * as api from './api.js';
import { JobImages } from './images.js';
import { TileFeed } from './tiles.js';
import { DecoderPool } from './decode.js';
import { Viewer } from './draw.js';
import { ConvergenceChart } from './chart.js';
import { METRICS } from './metrics.js';
import { legendGradient } from './tonemap.js';
import { formatLinear, formatSeconds, formatError } from './format.js';

const $ = (sel, root = document) => root.querySelector(sel);
const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'dataset') Object.assign(e.dataset, v);
    else if (k in e && typeof v !== 'string') e[k] = v;
    else e.setAttribute(k, v);
  }
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
};

const FINAL = new Set(['done', 'failed', 'cancelled']);
const UPLOAD = '__upload__';

const state = {
  params: null, // GET /params
  job: null, // JobPublic of the open job
  images: null,
  feed: null,
  stopEvents: null,
  viewer: null,
  chart: null,
  decoder: new DecoderPool(),
  jobsTimer: null,
  openSeq: 0,
};

// --- errors ------------------------------------------------------------------

function showError(err) {
  const banner = $('#error-banner');
  const text = $('#error-text');
  text.textContent = err instanceof api.ApiError ? err.message : `Error: ${err?.message ?? err}`;
  text.dataset.field = err?.field ?? '';
  text.dataset.message = err?.detail ?? err?.message ?? String(err);
  banner.hidden = false;
}

function showSubmitError(err) {
  const box = $('#submit-error');
  if (!err) {
    box.hidden = true;
    box.textContent = '';
    box.dataset.field = '';
    box.dataset.message = '';
    return;
  }
  box.hidden = false;
  box.textContent = err.message;
  box.dataset.field = err.field ?? '';
  box.dataset.message = err.detail ?? err.message;
}

// --- params and the render rows --------------------------------------------------

/**
 * GET /params, indexed: {integrators: {pt: {budget, params: [{name, type,
 * default, min, gt, max, doc}]}}, presets: {draft: {pt: {budget, params}}}}.
 */
function indexParams(raw) {
  const integrators = {};
  for (const i of raw?.integrators ?? []) integrators[i.name] = { budget: i.budget, params: i.params ?? [] };
  return { integrators, presets: raw?.presets ?? {} };
}

/** Budgets an integrator takes: its own unit, then the open-ended ones. */
function budgetsFor(integrator) {
  const unit = state.params?.integrators?.[integrator]?.budget ?? (integrator === 'pm' ? 'passes' : 'spp');
  return [unit, 'time_budget_s', 'target_rel_error'];
}

let renderCount = 0;

function addRenderRow(kind) {
  const integrators = Object.keys(state.params?.integrators ?? { pt: 1, pm: 1 });
  const integrator = kind === 'pm' ? 'pm' : 'pt';
  const names = new Set([...document.querySelectorAll('.r-name')].map((i) => i.value));
  let name = kind === 'pt_no_eta' ? 'pt_no_eta' : integrator;
  for (let k = 2; names.has(name); k++) name = `${kind === 'pt_no_eta' ? 'pt_no_eta' : integrator}${k}`;
  const row = el('div', { class: 'render-row', dataset: { row: String(renderCount++) } });
  const integ = el('select', { class: 'r-integrator' }, ...integrators.map((i) => el('option', { value: i }, i)));
  integ.value = integrator;
  const presetNames = Object.keys(state.params?.presets ?? {});
  const preset = el('select', { class: 'r-preset' }, el('option', { value: '' }, 'no preset'),
    ...presetNames.map((p) => el('option', { value: p }, p)));
  const budgetKind = el('select', { class: 'r-budget-kind' });
  const budgetValue = el('input', { class: 'r-budget-value', type: 'number', min: '0', step: 'any', value: '16' });
  const fillBudgets = () => {
    budgetKind.replaceChildren(...budgetsFor(integ.value).map((b) => el('option', { value: b }, b)),
      el('option', { value: '' }, "preset's"));
  };
  fillBudgets();
  budgetKind.addEventListener('change', () => (budgetValue.disabled = budgetKind.value === ''));
  // A preset brings its own budget; a budget given beside it wins.
  preset.addEventListener('change', () => {
    budgetKind.value = preset.value ? '' : budgetsFor(integ.value)[0];
    budgetValue.disabled = budgetKind.value === '';
  });
  const params = el('div', { class: 'r-params' });
  const remove = el('button', { type: 'button', class: 'r-remove', title: 'remove this render' }, '×');
  remove.addEventListener('click', () => row.remove());
  row.append(
    el('div', { class: 'row' },
      el('label', {}, 'name ', el('input', { class: 'r-name', value: name })),
      el('label', {}, 'integrator ', integ), remove),
    el('div', { class: 'row' }, el('label', {}, 'budget ', budgetKind), budgetValue, preset),
    el('details', {}, el('summary', {}, 'parameters'), params),
  );
  const fillParams = () => {
    params.replaceChildren(...paramInputs(integ.value));
    if (kind === 'pt_no_eta' && integ.value === 'pt') {
      const eta = params.querySelector('[data-param="eta_scaling"]');
      if (eta) eta.value = 'false';
    }
  };
  integ.addEventListener('change', () => {
    kind = integ.value;
    fillBudgets();
    fillParams();
  });
  fillParams();
  $('#renders').append(row);
  return row;
}

function paramInputs(integrator) {
  const list = state.params?.integrators?.[integrator]?.params ?? [];
  return list.map((p) => {
    let input;
    const has = (v) => v !== null && v !== undefined;
    const bounds = [has(p.min) && `≥ ${p.min}`, has(p.gt) && `> ${p.gt}`, has(p.max) && `≤ ${p.max}`]
      .filter(Boolean).join(', ');
    if (p.type === 'boolean') {
      input = el('select', {}, el('option', { value: '' }, `default (${p.default})`),
        el('option', { value: 'true' }, 'true'), el('option', { value: 'false' }, 'false'));
    } else {
      input = el('input', { type: 'number', step: p.type === 'integer' ? '1' : 'any', placeholder: String(p.default ?? '') });
      if (has(p.min)) input.min = String(p.min);
      if (has(p.max)) input.max = String(p.max);
    }
    input.dataset.param = p.name;
    input.dataset.type = p.type ?? '';
    input.classList.add('r-param');
    return el('label', { class: 'param', title: [p.doc, bounds].filter(Boolean).join(' · ') }, `${p.name} `, input);
  });
}

/** The renders part of the request body, from the rows. */
function readRenders() {
  return [...document.querySelectorAll('.render-row')].map((row) => {
    const r = { name: $('.r-name', row).value.trim(), integrator: $('.r-integrator', row).value, params: {} };
    const kind = $('.r-budget-kind', row).value;
    const value = $('.r-budget-value', row).value;
    if (kind && value !== '') r[kind] = Number(value);
    const preset = $('.r-preset', row).value;
    if (preset) r.preset = preset;
    for (const input of row.querySelectorAll('.r-param')) {
      if (input.value === '') continue;
      if (input.tagName === 'SELECT') r.params[input.dataset.param] = input.value === 'true';
      else r.params[input.dataset.param] = Number(input.value);
    }
    return r;
  });
}

// --- submitting ---------------------------------------------------------------------

/** The scene: an example's JSON, or the uploaded file's (its text as it is when it is not JSON). */
async function readScene() {
  const source = $('#scene-source').value;
  if (source !== UPLOAD) return structuredClone(await api.getExample(source));
  const file = $('#scene-file').files[0];
  if (!file) throw new api.ApiError(0, 'scene', 'choose a scene JSON file to upload');
  const text = await file.text();
  try {
    return JSON.parse(text);
  } catch {
    return text; // the API names what is wrong with it
  }
}

async function onSubmit(e) {
  e.preventDefault();
  showSubmitError(null);
  const button = $('#submit');
  button.disabled = true;
  try {
    const scene = await readScene();
    const w = $('#width').value;
    const h = $('#height').value;
    if ((w !== '' || h !== '') && scene && typeof scene === 'object' && !Array.isArray(scene)) {
      scene.camera = scene.camera ?? {};
      if (w !== '') scene.camera.width = Number(w);
      if (h !== '') scene.camera.height = Number(h);
    }
    const body = {
      scene,
      renders: readRenders(),
      tile_size: Number($('#tile-size').value || 32),
      seed: Number($('#seed').value || 0),
    };
    const meshes = $('#scene-source').value === UPLOAD ? [...$('#mesh-files').files] : [];
    const job = await api.submitJob(body, meshes);
    await refreshJobs();
    openJob(job.id);
  } catch (err) {
    showSubmitError(err instanceof api.ApiError ? err : new api.ApiError(0, '', String(err?.message ?? err)));
  } finally {
    button.disabled = false;
  }
}

// --- job list ------------------------------------------------------------------------

function progressText(r) {
  const passes = r.passes_total ? `${r.passes_done}/${r.passes_total}` : `${r.passes_done}`;
  return `${r.name}: ${r.status} · pass ${passes} · ${r.samples ?? 0} samples · ${formatSeconds(r.elapsed_s)} · err ${formatError(r.rel_error)}`;
}

function fraction(r) {
  if (r.status === 'done') return 1;
  if (!r.passes_total) return 0;
  const inPass = r.tiles_per_pass ? (r.tiles_done_current_pass ?? 0) / r.tiles_per_pass : 0;
  return Math.min(1, (r.passes_done + inPass) / r.passes_total);
}

// A job's entry in the list. Entries are updated in place, never replaced:
// status events arrive many times a second, and a button swapped out between
// mouse-down and mouse-up loses the click.
function renderJobItem(job) {
  const li = el('li', { class: 'job', dataset: { jobId: job.id } });
  const title = el('button', { type: 'button', class: 'job-open' }, `${job.id.slice(0, 8)} · ${job.width}×${job.height}`);
  title.addEventListener('click', () => openJob(job.id));
  li.append(el('div', { class: 'job-line' }, title, el('span', { class: 'status' })));
  for (const r of job.renders ?? []) {
    li.append(el('div', { class: 'job-render', dataset: { render: r.name } }, el('progress', { max: 1 }), el('span')));
  }
  li.append(el('div', { class: 'form-error', hidden: true }));
  const cancel = el('button', { type: 'button', class: 'job-cancel' }, 'cancel');
  cancel.addEventListener('click', () => cancel_(job.id));
  li.append(cancel);
  updateJobItem(li, job);
  return li;
}

function updateJobItem(li, job) {
  li.dataset.status = job.status;
  li.classList.toggle('open', job.id === state.job?.id);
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
  li.querySelector('.job-cancel').hidden = FINAL.has(job.status);
}

async function refreshJobs() {
  try {
    const { jobs } = await api.listJobs();
    jobs.sort((a, b) => String(b.created_at).localeCompare(String(a.created_at)));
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
    clearTimeout(state.jobsTimer);
    if (jobs.some((j) => !FINAL.has(j.status))) state.jobsTimer = setTimeout(refreshJobs, 3000);
  } catch (err) {
    showError(err);
  }
}

async function refreshWorkers() {
  try {
    const res = await api.listWorkers();
    const list = Array.isArray(res) ? res : res.workers ?? [];
    const w = $('#workers');
    w.dataset.count = String(list.length);
    w.textContent = `workers: ${list.length}`;
  } catch {
    /* the header is informative only */
  }
}

async function cancel_(id) {
  try {
    await api.cancelJob(id);
  } catch (err) {
    showError(err);
  }
  refreshJobs();
  if (state.job?.id === id) updateJob(await api.getJob(id).catch(() => state.job));
}

// --- the open job ------------------------------------------------------------------

function closeJob() {
  state.stopEvents?.();
  state.stopEvents = null;
  state.feed?.close();
  state.feed = null;
  state.job = null;
  state.images = null;
  state.viewer.setImages(null);
}

async function openJob(id) {
  const seq = ++state.openSeq;
  closeJob();
  const view = $('#job-view');
  view.dataset.jobId = id;
  view.dataset.synced = 'false';
  if (location.hash !== `#job=${id}`) history.replaceState(null, '', `#job=${id}`);
  let job;
  try {
    job = await api.getJob(id);
  } catch (err) {
    showError(err);
    return;
  }
  if (seq !== state.openSeq) return;
  state.job = job;
  state.images = new JobImages(job);
  $('#empty-view').hidden = true;
  $('#job-body').hidden = false;
  $('#job-title').textContent = `Job ${job.id}`;
  fillPickers(job);
  state.viewer.setImages(state.images);
  applyControls();
  state.viewer.fit();
  state.chart.reset(job.renders.map((r) => r.name));
  for (const r of job.renders) {
    api.getHistory(job.id, r.name).then((h) => seq === state.openSeq && state.chart.setHistory(r.name, h.points ?? []), () => {});
  }
  state.feed = new TileFeed({
    images: state.images,
    fetchTile: (render, index, signal) => api.fetchTileExr(job.id, render, index, signal),
    fetchFull: (render, signal) => api.fetchRenderExr(job.id, render, signal),
    decode: (buffer) => state.decoder.decode(buffer),
    onApplied: () => state.viewer.invalidate(),
    onError: (err) => console.warn('tile fetch:', err.message),
  });
  updateJob(job);
  if (job.status !== 'queued') state.feed.refresh();
  if (FINAL.has(job.status)) {
    markSynced(seq);
    return;
  }
  const feed = state.feed;
  state.stopEvents = api.followEvents(job.id, {
    open: (reconnected) => reconnected && feed.refresh(),
    tile: (ev) => {
      if (!ev) return;
      feed.announce(ev);
      state.chart.add(ev.render, ev);
      // Elapsed time and the estimate are the render's; samples are the tile's,
      // so the render's sample count comes with status events only.
      const r = state.job?.renders.find((x) => x.name === ev.render);
      if (r && ev.elapsed_s !== undefined) {
        r.elapsed_s = ev.elapsed_s;
        if (ev.rel_error !== undefined && ev.rel_error !== null) r.rel_error = ev.rel_error;
        scheduleDetails();
      }
    },
    status: (j) => j && seq === state.openSeq && updateJob(j),
    end: async () => {
      if (seq !== state.openSeq) return;
      try {
        updateJob(await api.getJob(job.id));
      } catch (err) {
        showError(err);
      }
      for (const r of job.renders) {
        api.getHistory(job.id, r.name).then((h) => seq === state.openSeq && state.chart.setHistory(r.name, h.points ?? []), () => {});
      }
      feed.refresh();
      markSynced(seq);
      refreshJobs();
    },
  });
}

async function markSynced(seq) {
  const feed = state.feed;
  if (!feed) return;
  await feed.idle();
  if (seq !== state.openSeq) return;
  // One more frame so that the canvases show what the images hold.
  await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  $('#job-view').dataset.synced = 'true';
  refreshReadout();
}

// Status events can come once per tile: the job's state is kept at once, and
// the DOM that shows it is redrawn at most five times a second.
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
  $('#job-view').dataset.status = job.status;
  if (FINAL.has(job.status)) renderJobDetails(job);
  else scheduleDetails();
}

function renderJobDetails(job) {
  $('#job-status').textContent = job.status;
  $('#job-status').className = `status s-${job.status}`;
  const errBox = $('#job-error');
  if (job.error) {
    errBox.hidden = false;
    errBox.textContent = `${job.error.field ? `${job.error.field}: ` : ''}${job.error.message}`;
    errBox.dataset.field = job.error.field ?? '';
  } else {
    errBox.hidden = true;
  }
  $('#cancel-job').hidden = FINAL.has(job.status);
  $('#downloads').replaceChildren(...job.renders.map((r) =>
    el('a', { class: 'download', href: api.urls.renderExr(job.id, r.name), download: `${job.id}-${r.name}.exr`, dataset: { render: r.name } }, `${r.name}.exr`)));
  renderProgress(job);
  const li = document.querySelector(`#jobs li[data-job-id="${CSS.escape(job.id)}"]`);
  if (li) updateJobItem(li, job);
}

function renderProgress(job) {
  $('#progress tbody').replaceChildren(...job.renders.map((r) => el('tr', {
    dataset: { render: r.name, status: r.status, passesDone: String(r.passes_done ?? 0), samples: String(r.samples ?? 0),
      relError: r.rel_error === null || r.rel_error === undefined ? '' : String(r.rel_error) },
  },
  el('td', {}, r.name), el('td', {}, r.integrator), el('td', {}, r.status),
  el('td', {}, r.passes_total ? `${r.passes_done}/${r.passes_total}` : String(r.passes_done ?? 0)),
  el('td', {}, r.tiles_per_pass ? `${r.tiles_done_current_pass ?? 0}/${r.tiles_per_pass} tiles` : '–'),
  el('td', {}, String(r.samples ?? 0)), el('td', {}, formatSeconds(r.elapsed_s)), el('td', {}, formatError(r.rel_error)))));
}

// --- view controls -----------------------------------------------------------------

function fillPickers(job) {
  const names = job.renders.map((r) => r.name);
  for (const [id, pick] of [['#pick-a', names[0]], ['#pick-b', names[1] ?? names[0]], ['#pick-ref', names[1] ?? names[0]]]) {
    const s = $(id);
    s.replaceChildren(...names.map((n) => el('option', { value: n }, n)));
    s.value = pick;
  }
}

function applyControls() {
  const layout = document.querySelector('input[name="layout"]:checked').value;
  const exposure = Number($('#exposure').value);
  $('#exposure-value').textContent = exposure.toFixed(1);
  const tonemap = $('#tonemap').value;
  document.body.dataset.layout = layout;
  $('#legend').hidden = layout !== 'diff';
  $('#falsecolor-legend').hidden = !(tonemap === 'falsecolor' && layout !== 'diff');
  state.viewer.set({
    layout,
    exposure,
    tonemap,
    a: $('#pick-a').value || null,
    b: $('#pick-b').value || null,
    ref: $('#pick-ref').value || null,
    metric: $('#metric').value,
    split: Number($('#split').value),
  });
}

function onDiffStats(s) {
  $('#legend-bar').style.background = legendGradient(s.signed);
  $('#legend-min').textContent = s.signed ? formatLinear(-s.range) : '0';
  $('#legend-max').textContent = formatLinear(s.range);
  const box = $('#diff-stats');
  box.dataset.metric = s.metric;
  box.dataset.a = s.a;
  box.dataset.ref = s.ref;
  box.dataset.meanRelativeError = String(s.meanRelativeError);
  box.dataset.max = String(s.max);
  box.dataset.mean = String(s.mean);
  box.dataset.range = String(s.range);
  box.textContent = `mean relative error ${s.meanRelativeError.toPrecision(4)} · mean ${formatLinear(s.mean)} · max ${formatLinear(s.max)}`;
}

// --- pixel readout -------------------------------------------------------------------

let hover = null;

function refreshReadout() {
  const table = $('#readout');
  const body = $('#readout tbody');
  if (!hover || !state.images) {
    table.dataset.x = '';
    table.dataset.y = '';
    $('#readout-pos').textContent = '– (hover the image)';
    body.replaceChildren();
    return;
  }
  const { x, y } = hover;
  table.dataset.x = String(x);
  table.dataset.y = String(y);
  $('#readout-pos').textContent = `(${x}, ${y})`;
  const rows = [];
  for (const name of state.images.names()) {
    const [r, g, b] = state.images.get(name).pixel(x, y);
    const shown = [r, g, b].map(formatLinear);
    const disp = state.viewer.displayed(name, x, y) ?? [0, 0, 0];
    rows.push(el('tr', { dataset: { render: name, r: shown[0], g: shown[1], b: shown[2], display: disp.join(',') } },
      el('td', {}, name), ...shown.map((s) => el('td', { class: 'num' }, s)),
      el('td', {}, el('span', { class: 'swatch', style: `background: rgb(${disp.join(',')})` }), ` ${disp.join(', ')}`)));
  }
  const dv = state.viewer.diffValue(x, y);
  if (dv !== null) {
    rows.push(el('tr', { class: 'diff-row', dataset: { render: 'difference', value: String(dv) } },
      el('td', {}, METRICS[$('#metric').value].label), el('td', { class: 'num', colspan: '3' }, formatLinear(dv)), el('td', {})));
  }
  body.replaceChildren(...rows);
}

// --- start ------------------------------------------------------------------------------

async function loadExamples() {
  const select = $('#scene-source');
  try {
    const res = await api.listExamples();
    const names = Array.isArray(res) ? res : res.scenes ?? res.examples ?? [];
    const opts = names.map((n) => (typeof n === 'string' ? n : n.name));
    select.replaceChildren(...opts.map((n) => el('option', { value: n }, n)), el('option', { value: UPLOAD }, 'upload a scene…'));
    select.value = opts.includes('cornell') ? 'cornell' : opts[0] ?? UPLOAD;
  } catch (err) {
    select.replaceChildren(el('option', { value: UPLOAD }, 'upload a scene…'));
    select.value = UPLOAD;
    showError(err);
  }
  $('#upload-fields').hidden = select.value !== UPLOAD;
}

async function start() {
  state.viewer = new Viewer($('#panels'), {
    onHover: (px) => {
      hover = px;
      refreshReadout();
    },
    onFrame: () => hover && refreshReadout(),
    onDiffStats,
    onSplit: (v) => ($('#split').value = String(v)),
  });
  state.chart = new ConvergenceChart($('#chart'));
  $('#metric').replaceChildren(...Object.entries(METRICS).map(([k, m]) => el('option', { value: k }, m.label)));
  $('#metric').value = 'relative';
  $('#fc-bar').style.background = legendGradient(false);

  $('#error-close').addEventListener('click', () => ($('#error-banner').hidden = true));
  $('#job-form').addEventListener('submit', onSubmit);
  $('#scene-source').addEventListener('change', () => ($('#upload-fields').hidden = $('#scene-source').value !== UPLOAD));
  for (const b of document.querySelectorAll('[data-add]')) b.addEventListener('click', () => addRenderRow(b.dataset.add));
  for (const c of document.querySelectorAll('input[name="layout"], #tonemap, #pick-a, #pick-b, #pick-ref, #metric')) {
    c.addEventListener('change', applyControls);
  }
  $('#exposure').addEventListener('input', applyControls);
  $('#split').addEventListener('input', applyControls);
  $('#fit').addEventListener('click', () => state.viewer.fit());
  $('#cancel-job').addEventListener('click', () => state.job && cancel_(state.job.id));
  window.addEventListener('error', (e) => showError(e.error ?? e.message));
  window.addEventListener('unhandledrejection', (e) => showError(e.reason));

  try {
    state.params = indexParams(await api.getParams());
  } catch (err) {
    showError(err);
  }
  addRenderRow('pt');
  addRenderRow('pm');
  await Promise.all([loadExamples(), refreshJobs(), refreshWorkers()]);
  const m = /^#job=(.+)$/.exec(location.hash);
  if (m) openJob(decodeURIComponent(m[1]));
}

// Hooks for tests and tooling (stable, not scraped from text).
window.snell = {
  state,
  openJob,
  displayed: (render, x, y) => state.viewer?.displayed(render, x, y),
  frameStats: () => ({ ...state.viewer.stats, decoder: state.decoder.mode, feed: state.feed?.stats }),
};

start().then(
  () => (window.snellReady = true),
  (err) => {
    window.snellReady = true;
    showError(err);
  },
);
