// The job form: scene (an example, or an upload of files, a folder or a zip),
// size, tiles, seed and the renders, built from GET /api/v1/params. A
// rejected submission shows the service's field and message as they are,
// and highlights the form control that field names.
import * as api from '../api.js';
import { matchMeshes, unzipEntries, folderOf, normalizePath, MAX_UNPACKED_BYTES } from '../upload.js';
import { $, $$, el } from './dom.js';
import { state } from './state.js';

const UPLOAD = '__upload__';

/**
 * GET /params, indexed: {integrators: {pt: {budget, params: [{name, type,
 * default, min, gt, max, doc}]}}, presets: {draft: {pt: {budget, params}}}}.
 */
export function indexParams(raw) {
  const integrators = {};
  for (const i of raw?.integrators ?? []) integrators[i.name] = { budget: i.budget, params: i.params ?? [] };
  return { integrators, presets: raw?.presets ?? {} };
}

/** Budgets an integrator takes: its own unit, then the open-ended ones. */
function budgetsFor(integrator) {
  return [state.params?.integrators?.[integrator]?.budget, 'time_budget_s', 'target_rel_error'].filter(Boolean);
}

let renderCount = 0;

export function addRenderRow(kind) {
  const integrators = Object.keys(state.params?.integrators ?? {});
  const integrator = integrators.includes(kind) ? kind : integrators.includes('pt') ? 'pt' : integrators[0];
  const base = kind === 'pt_no_eta' ? 'pt_no_eta' : integrator;
  const names = new Set($$('.r-name').map((i) => i.value));
  let name = base;
  for (let k = 2; names.has(name); k++) name = `${base}${k}`;
  const row = el('div', { class: 'render-row', dataset: { row: String(renderCount++) } });
  const integ = el('select', { class: 'r-integrator' }, ...integrators.map((i) => el('option', { value: i }, i)));
  integ.value = integrator;
  const preset = el('select', { class: 'r-preset' }, el('option', { value: '' }, 'no preset'),
    ...Object.keys(state.params?.presets ?? {}).map((p) => el('option', { value: p }, p)));
  const budgetKind = el('select', { class: 'r-budget-kind' });
  const budgetValue = el('input', { class: 'r-budget-value', type: 'number', min: '0', step: 'any', value: '16' });
  const fillBudgets = () => budgetKind.replaceChildren(...budgetsFor(integ.value).map((b) => el('option', { value: b }, b)),
    el('option', { value: '' }, "preset's"));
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
    if (kind === 'pt_no_eta') {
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
  return $$('.render-row').map((row) => {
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

// --- uploads -------------------------------------------------------------------------

/** The uploaded files: [{path, blob, picked}], zips unpacked, as the inputs change. */
let pool = [];
let poolReady = Promise.resolve();

async function readPool() {
  const out = [];
  for (const f of $('#mesh-files').files) {
    if (/\.zip$/i.test(f.name)) {
      if (f.size > MAX_UNPACKED_BYTES) throw new api.ApiError(0, 'upload', `${f.name} is over ${MAX_UNPACKED_BYTES} bytes`);
      for (const e of unzipEntries(new Uint8Array(await f.arrayBuffer()))) out.push({ ...e, picked: false });
    } else {
      out.push({ path: f.name, blob: f, picked: true });
    }
  }
  for (const f of $('#mesh-folder').files) {
    // webkitRelativePath starts with the chosen folder's own name.
    const path = normalizePath(f.webkitRelativePath || f.name).split('/').slice(1).join('/') || f.name;
    out.push({ path, blob: f, picked: false });
  }
  return out;
}

async function onFilesChanged() {
  showSubmitError(null);
  try {
    pool = await readPool();
  } catch (err) {
    pool = [];
    showSubmitError(err instanceof api.ApiError ? err : new api.ApiError(0, 'upload', String(err?.message ?? err)));
  }
  const scenes = pool.filter((e) => /\.json$/i.test(e.path));
  $('#scene-pick').replaceChildren(...scenes.map((e) => el('option', { value: e.path }, e.path)));
  $('#scene-pick-label').hidden = !scenes.length || $('#scene-file').files.length > 0;
  $('#upload-summary').textContent = pool.length ? `${pool.length} file${pool.length > 1 ? 's' : ''} to match against the scene's meshes` : '';
}

/** The scene ({scene, sceneDir, entry}): an example's JSON, or the uploaded file's (its text when it is not JSON). */
async function readScene() {
  const source = $('#scene-source').value;
  if (source !== UPLOAD) return { scene: structuredClone(await api.getExample(source)), sceneDir: '', entry: null, label: source };
  let file = $('#scene-file').files[0];
  let entry = null;
  if (!file && $('#scene-pick').value) {
    entry = pool.find((e) => e.path === $('#scene-pick').value);
    file = entry?.blob;
  }
  if (!file) throw new api.ApiError(0, 'scene', 'choose a scene JSON file to upload');
  const text = await file.text();
  const label = (entry?.path ?? file.name).replace(/^.*\//, '').replace(/\.json$/i, '');
  let scene = text;
  try {
    scene = JSON.parse(text);
  } catch {
    /* the API names what is wrong with it */
  }
  return { scene, sceneDir: entry ? folderOf(entry.path) : '', entry, label };
}

// --- errors --------------------------------------------------------------------------

/** The control an error's field path names, or null. */
export function controlFor(field) {
  if (!field) return null;
  const row = /^renders\[(\d+)\](?:\.(\w+))?(?:\.(\w+))?/.exec(field);
  if (row) {
    const r = $$('.render-row')[Number(row[1])];
    if (!r) return $('#renders');
    const [, , key, param] = row;
    if (key === 'params' && param) return r.querySelector(`[data-param="${CSS.escape(param)}"]`) ?? r;
    if (['spp', 'passes', 'time_budget_s', 'target_rel_error'].includes(key)) return $('.r-budget-value', r);
    return { name: $('.r-name', r), integrator: $('.r-integrator', r), preset: $('.r-preset', r) }[key] ?? r;
  }
  if (field === 'renders') return $('#renders');
  if (field === 'tile_size') return $('#tile-size');
  if (field === 'seed') return $('#seed');
  const upload = $('#scene-source').value === UPLOAD;
  if (field === 'scene.camera.width' && $('#width').value !== '') return $('#width');
  if (field === 'scene.camera.height' && $('#height').value !== '') return $('#height');
  if (field === 'upload' || field === 'files' || /\.mesh\.(file|blob)$/.test(field)) {
    return $('#mesh-files').files.length || !$('#mesh-folder').files.length ? $('#mesh-files') : $('#mesh-folder');
  }
  if (field === 'scene' || field.startsWith('scene.') || field === 'job') {
    return upload ? ($('#scene-file').files.length || !$('#scene-pick').value ? $('#scene-file') : $('#scene-pick')) : $('#scene-source');
  }
  return null;
}

function clearHighlight() {
  for (const c of $$('#job-form .invalid')) {
    c.classList.remove('invalid');
    c.removeAttribute('aria-invalid');
  }
}

export function showSubmitError(err) {
  const box = $('#submit-error');
  clearHighlight();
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
  const control = controlFor(err.field);
  if (control) {
    control.classList.add('invalid');
    control.setAttribute('aria-invalid', 'true');
    control.closest('details')?.setAttribute('open', '');
  }
}

// --- submitting ---------------------------------------------------------------------

async function onSubmit(e, onSubmitted) {
  e.preventDefault();
  showSubmitError(null);
  const button = $('#submit');
  button.disabled = true;
  try {
    await poolReady;
    const { scene, sceneDir, entry, label } = await readScene();
    const w = $('#width').value;
    const h = $('#height').value;
    if ((w !== '' || h !== '') && scene && typeof scene === 'object' && !Array.isArray(scene)) {
      scene.camera = scene.camera ?? {};
      if (w !== '') scene.camera.width = Number(w);
      if (h !== '') scene.camera.height = Number(h);
    }
    const body = { scene, renders: readRenders(), seed: Number($('#seed').value || 0), name: label.slice(0, 64) };
    if ($('#tile-size').value !== '') body.tile_size = Number($('#tile-size').value);
    let files = [];
    if ($('#scene-source').value === UPLOAD) {
      const matched = matchMeshes(scene, pool.filter((p) => p !== entry), sceneDir);
      if (matched.errors.length) throw new api.ApiError(0, matched.errors[0].field, matched.errors[0].message);
      files = matched.files;
    }
    const job = await api.submitJob(body, files);
    await onSubmitted(job);
  } catch (err) {
    showSubmitError(err instanceof api.ApiError ? err : new api.ApiError(0, '', String(err?.message ?? err)));
  } finally {
    button.disabled = false;
  }
}

async function loadExamples() {
  const select = $('#scene-source');
  try {
    const { scenes } = await api.listExamples();
    const names = scenes.map((s) => s.name);
    select.replaceChildren(...names.map((n) => el('option', { value: n }, n)), el('option', { value: UPLOAD }, 'upload a scene…'));
    select.value = names.includes('cornell') ? 'cornell' : names[0] ?? UPLOAD;
  } catch (err) {
    select.replaceChildren(el('option', { value: UPLOAD }, 'upload a scene…'));
    select.value = UPLOAD;
    throw err;
  }
  $('#upload-fields').hidden = select.value !== UPLOAD;
}

/** Wire the form; onSubmitted(job) runs after a job was accepted. */
export async function initForm({ openapi, onSubmitted }) {
  // The service's defaults, from its schema, as the placeholders of the fields left empty.
  const defaults = openapi?.components?.schemas?.JobCreate?.properties ?? {};
  $('#tile-size').placeholder = String(defaults.tile_size?.default ?? '');
  $('#job-form').addEventListener('submit', (e) => onSubmit(e, onSubmitted));
  $('#scene-source').addEventListener('change', () => ($('#upload-fields').hidden = $('#scene-source').value !== UPLOAD));
  for (const id of ['#mesh-files', '#mesh-folder', '#scene-file']) {
    $(id).addEventListener('change', () => (poolReady = onFilesChanged()));
  }
  for (const b of $$('[data-add]')) b.addEventListener('click', () => addRenderRow(b.dataset.add));
  // Editing a highlighted control takes its mark away.
  $('#job-form').addEventListener('input', (e) => e.target.classList?.remove('invalid'));
  state.params = indexParams(await api.getParams());
  addRenderRow('pt');
  addRenderRow('pm');
  await loadExamples();
}
