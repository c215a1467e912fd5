// The view controls: layout and A/B/reference pickers, channel, tone map,
// exposure, offset, gamma and the false-colour range; the legends with their
// ticks, the per-image histograms, the pixel readout, the zoom level, and
// the keyboard shortcuts with their help overlay.
import { METRICS } from '../metrics.js';
import { CHANNELS, hasChannel } from '../channels.js';
import { legendGradient, log2Ticks, displayRange, DEFAULT_FALSE_COLOR_RANGE } from '../tonemap.js';
import { logLuminanceHistogram } from '../histogram.js';
import { formatLinear } from '../format.js';
import { $, $$, el, typing } from './dom.js';
import { state } from './state.js';

const LAYOUTS = ['single', 'side', 'split', 'diff'];
const HISTOGRAM_MS = 500; // histograms follow arriving tiles at most this often

// --- pickers and options ------------------------------------------------------------

/** Fill A, B and reference with the job's images; picks: {a, b, ref} to select. */
export function fillPickers(picks = {}) {
  const images = state.images;
  if (!images) return;
  const names = images.names();
  const renders = images.renderNames();
  const label = (n) => (images.reference?.name === n ? `reference (${images.reference.label})` : n);
  const want = {
    a: picks.a ?? $('#pick-a').value,
    b: picks.b ?? $('#pick-b').value,
    ref: picks.ref ?? $('#pick-ref').value,
  };
  const fallback = { a: renders[0], b: renders[1] ?? renders[0], ref: images.reference?.name ?? renders[1] ?? renders[0] };
  for (const k of ['a', 'b', 'ref']) {
    const s = $(`#pick-${k}`);
    s.replaceChildren(...names.map((n) => el('option', { value: n }, label(n))));
    s.value = names.includes(want[k]) ? want[k] : fallback[k];
  }
}

function options() {
  let lo = Number($('#fc-lo').value);
  let hi = Number($('#fc-hi').value);
  if (!Number.isFinite(lo) || !Number.isFinite(hi) || hi <= lo) [lo, hi] = DEFAULT_FALSE_COLOR_RANGE;
  return {
    layout: $('input[name="layout"]:checked').value,
    exposure: Number($('#exposure').value),
    offset: Number($('#offset').value),
    gamma: Number($('#gamma').value),
    tonemap: $('#tonemap').value,
    range: [lo, hi],
    channel: $('#channel').value,
    a: $('#pick-a').value || null,
    b: $('#pick-b').value || null,
    ref: $('#pick-ref').value || null,
    metric: $('#metric').value,
    split: Number($('#split').value),
  };
}

/** The images lack the channels the picked channel needs: fetch them again with the extra channels. */
export function needsExtras() {
  return Boolean(CHANNELS[$('#channel').value]?.needs);
}

export function applyControls() {
  const o = options();
  $('#exposure-value').textContent = o.exposure.toFixed(1);
  $('#offset-value').textContent = o.offset.toFixed(2);
  $('#gamma-value').textContent = o.gamma.toFixed(2);
  document.body.dataset.layout = o.layout;
  document.body.dataset.tonemap = o.tonemap;
  $('#legend').hidden = o.layout !== 'diff';
  $('#falsecolor-legend').hidden = o.tonemap !== 'falsecolor';
  renderFalseColorTicks(o.range);
  const before = state.viewer.opts.channel;
  state.viewer.set(o);
  if (o.channel !== before && state.images && needsExtras()) {
    const missing = state.images.renderNames().filter((n) => !hasChannel(state.images.get(n), o.channel));
    for (const n of missing) state.feed?.refresh(n);
  }
  scheduleHistograms(true);
  refreshReadout();
}

function renderFalseColorTicks(range) {
  const ticks = log2Ticks(range);
  const box = $('#fc-ticks');
  box.dataset.ticks = JSON.stringify(ticks.map((t) => t.stop));
  box.replaceChildren(...ticks.map((t) => {
    const tick = el('span', { class: 'tick', dataset: { stop: String(t.stop) } }, '2', el('sup', {}, String(t.stop)));
    tick.style.left = `${(100 * t.at).toFixed(2)}%`;
    return tick;
  }));
}

function onDiffStats(s) {
  $('#legend-bar').style.background = legendGradient(s.signed);
  $('#legend-min').textContent = s.signed ? formatLinear(-s.range) : '0';
  $('#legend-max').textContent = formatLinear(s.range);
  const box = $('#diff-stats');
  Object.assign(box.dataset, {
    metric: s.metric, a: s.a, ref: s.ref, meanRelativeError: String(s.meanRelativeError), max: String(s.max),
    mean: String(s.mean), range: String(s.range),
  });
  box.textContent = `mean relative error ${s.meanRelativeError.toPrecision(4)} · mean ${formatLinear(s.mean)} · max ${formatLinear(s.max)}`;
}

function onView() {
  const z = state.viewer.zoom;
  const out = $('#zoom');
  out.dataset.zoom = z === null ? '' : String(z);
  out.textContent = z === null ? '–' : z >= 1 ? `${Number(z.toPrecision(3))}×` : `${Number((100 * z).toPrecision(3))}%`;
}

// --- histograms ---------------------------------------------------------------------

let histogramTimer = null;
let histogramAt = 0;
const cache = new WeakMap(); // RenderImage -> {key, h}

/** Recompute the histograms soon (now when asked: a control changed). */
export function scheduleHistograms(now = false) {
  if (now) {
    clearTimeout(histogramTimer);
    histogramTimer = null;
    renderHistograms();
    return;
  }
  if (histogramTimer) return;
  const wait = Math.max(0, HISTOGRAM_MS - (performance.now() - histogramAt));
  histogramTimer = setTimeout(() => {
    histogramTimer = null;
    renderHistograms();
  }, wait);
}

function renderHistograms() {
  histogramAt = performance.now();
  const box = $('#histograms');
  const images = state.images;
  if (!images) {
    box.replaceChildren();
    return;
  }
  const o = state.viewer.opts;
  const [dlo, dhi] = displayRange(o);
  const values = (name) => {
    const img = images.get(name);
    if (o.channel === 'rgb') return img.rgb;
    return state.viewer.layers.get(name)?.values ?? null;
  };
  let pending = false;
  const items = images.names().map((name) => {
    const img = images.get(name);
    let item = box.querySelector(`.histogram[data-image="${CSS.escape(name)}"]`);
    const shown = img.hasData && hasChannel(img, o.channel);
    const v = shown ? values(name) : null;
    if (shown && !v) {
      pending = true; // the channel's values come with the next frame
      if (item) return item;
    }
    // The counts depend on the data and the channel only, not on exposure: keep them while neither changed.
    const key = o.channel === 'rgb' ? `${img.version}` : null;
    let h = key !== null && cache.get(img)?.key === key ? cache.get(img).h : null;
    if (!h && v) {
      h = logLuminanceHistogram(v, img.width * img.height);
      cache.set(img, { key, h });
    }
    if (!item) {
      item = el('figure', { class: 'histogram', dataset: { image: name } },
        el('canvas', { width: 256, height: 64 }), el('figcaption', {}));
    }
    Object.assign(item.dataset, {
      channel: o.channel, stride: h ? String(h.stride) : '', lo: h ? String(h.lo) : '', hi: h ? String(h.hi) : '', counts: h ? JSON.stringify([...h.counts]) : '[]',
      below: h ? String(h.below) : '', nonpositive: h ? String(h.nonpositive) : '', displayLo: String(dlo), displayHi: String(dhi),
    });
    const label = images.reference?.name === name ? `reference (${images.reference.label})` : name;
    item.querySelector('figcaption').textContent = h
      ? `${label}: log₂ luminance ${h.lo} … ${h.hi}${h.nonpositive ? `, ${h.nonpositive} ≤ 0` : ''}` : `${label}: no data`;
    drawHistogram(item.querySelector('canvas'), h, dlo, dhi);
    return item;
  });
  box.replaceChildren(...items);
  if (pending) scheduleHistograms();
}

function drawHistogram(canvas, h, dlo, dhi) {
  const ctx = canvas.getContext('2d');
  const { width: w, height: ht } = canvas;
  ctx.fillStyle = '#101114';
  ctx.fillRect(0, 0, w, ht);
  if (!h) return;
  const at = (stop) => ((stop - h.lo) / (h.hi - h.lo)) * w;
  // The display range: what shows between black and white (or the false-colour range).
  const x0 = Math.max(0, Number.isFinite(dlo) ? at(dlo) : 0);
  const x1 = Math.min(w, at(dhi));
  ctx.fillStyle = 'rgba(76, 201, 240, 0.18)';
  if (x1 > x0) ctx.fillRect(x0, 0, x1 - x0, ht);
  ctx.strokeStyle = '#4cc9f0';
  ctx.beginPath();
  for (const x of [x0, x1]) if (x > 0 && x < w) (ctx.moveTo(x + 0.5, 0), ctx.lineTo(x + 0.5, ht));
  ctx.stroke();
  const max = Math.max(1, ...h.counts);
  const bw = w / h.bins;
  ctx.fillStyle = '#d9dce3';
  h.counts.forEach((c, k) => {
    const bh = c ? Math.max(1, (Math.log1p(c) / Math.log1p(max)) * (ht - 2)) : 0;
    ctx.fillRect(k * bw, ht - bh, Math.max(1, bw - 1), bh);
  });
}

// --- pixel readout ------------------------------------------------------------------

let hover = null;

export function refreshReadout() {
  const table = $('#readout');
  const body = $('#readout tbody');
  const viewer = state.viewer;
  const names = viewer.channelNames();
  const wide = names.length === 3;
  for (let c = 0; c < 3; c++) {
    const th = $(`#readout-c${c}`);
    th.textContent = wide ? names[c] : c === 0 ? names[0] : '';
  }
  table.dataset.channel = viewer.opts.channel;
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
    const values = viewer.channelValues(name, x, y);
    const shown = values ? values.map(formatLinear) : ['–'];
    const disp = viewer.displayed(name, x, y) ?? [0, 0, 0];
    const swatch = el('span', { class: 'swatch' });
    swatch.style.background = `rgb(${disp.join(',')})`;
    const cells = wide || shown.length === 3 ? shown.map((s) => el('td', { class: 'num' }, s))
      : [el('td', { class: 'num', colspan: '3' }, shown[0])];
    rows.push(el('tr', {
      dataset: { render: name, r: shown[0] ?? '', g: shown[1] ?? '', b: shown[2] ?? '', values: JSON.stringify(values), display: disp.join(',') },
    }, el('td', {}, state.images.reference?.name === name ? 'reference' : name), ...cells, el('td', {}, swatch, ` ${disp.join(', ')}`)));
  }
  const dv = viewer.diffValue(x, y);
  if (dv !== null) {
    rows.push(el('tr', { class: 'diff-row', dataset: { render: 'difference', value: String(dv) } },
      el('td', {}, METRICS[$('#metric').value].label), el('td', { class: 'num', colspan: '3' }, formatLinear(dv)), el('td', {})));
  }
  body.replaceChildren(...rows);
}

// --- keys -----------------------------------------------------------------------------

function cycleSelect(select, step) {
  const n = select.options.length;
  if (!n) return;
  select.selectedIndex = (select.selectedIndex + step + n) % n;
}

function nudge(input, step) {
  input.value = String(Math.min(Number(input.max), Math.max(Number(input.min), Number(input.value) + step)));
}

function setLayout(layout) {
  $(`input[name="layout"][value="${layout}"]`).checked = true;
}

/** The keyboard shortcuts (the help overlay lists them). Returns whether the key was one. */
function onKey(e) {
  if (e.ctrlKey || e.metaKey || e.altKey || typing(e) || $('#token-dialog').open) return false;
  const help = $('#help');
  if (e.key === '?') {
    if (help.open) help.close();
    else help.showModal();
    return true;
  }
  if (help.open || !state.images) return false;
  const diff = $('input[name="layout"]:checked').value === 'diff';
  switch (e.key) {
    case 'x': {
      const [a, other] = [$('#pick-a'), diff ? $('#pick-ref') : $('#pick-b')];
      [a.value, other.value] = [other.value, a.value];
      break;
    }
    case ']': cycleSelect($('#pick-a'), 1); break;
    case '[': cycleSelect($('#pick-a'), -1); break;
    case '1': case '2': case '3': case '4': setLayout(LAYOUTS[Number(e.key) - 1]); break;
    case 'e': nudge($('#exposure'), 0.5); break;
    case 'E': nudge($('#exposure'), -0.5); break;
    case 'o': nudge($('#offset'), 0.05); break;
    case 'O': nudge($('#offset'), -0.05); break;
    case 'r':
      $('#exposure').value = '0';
      $('#offset').value = '0';
      $('#gamma').value = '2.2';
      break;
    case 'c': cycleSelect($('#channel'), 1); break;
    case 'C': cycleSelect($('#channel'), -1); break;
    case 't': cycleSelect($('#tonemap'), 1); break;
    case 'T': cycleSelect($('#tonemap'), -1); break;
    case 'f': state.viewer.fit(); return true;
    case '0': state.viewer.oneToOne(); return true;
    case '+': case '=': state.viewer.zoomBy(2); return true;
    case '-': case '_': state.viewer.zoomBy(0.5); return true;
    default: return false;
  }
  applyControls();
  return true;
}

export function initControls() {
  state.viewer.hooks.onHover = (px) => {
    hover = px;
    refreshReadout();
  };
  state.viewer.hooks.onFrame = () => {
    if (hover) refreshReadout();
    scheduleHistograms();
  };
  state.viewer.hooks.onDiffStats = onDiffStats;
  state.viewer.hooks.onSplit = (v) => ($('#split').value = String(v));
  state.viewer.hooks.onView = onView;
  $('#metric').replaceChildren(...Object.entries(METRICS).map(([k, m]) => el('option', { value: k }, m.label)));
  $('#metric').value = 'relative';
  $('#channel').replaceChildren(...Object.entries(CHANNELS).map(([k, c]) => el('option', { value: k }, c.label)));
  $('#fc-bar').style.background = legendGradient(false);
  for (const c of $$('input[name="layout"], #tonemap, #channel, #pick-a, #pick-b, #pick-ref, #metric, #fc-lo, #fc-hi')) {
    c.addEventListener('change', applyControls);
  }
  for (const c of $$('#exposure, #offset, #gamma, #split')) c.addEventListener('input', applyControls);
  $('#fit').addEventListener('click', () => state.viewer.fit());
  $('#one-to-one').addEventListener('click', () => state.viewer.oneToOne());
  $('#help-open').addEventListener('click', () => $('#help').showModal());
  document.addEventListener('keydown', (e) => {
    if (onKey(e)) e.preventDefault();
  });
}
