// Drawing: 2D canvases. Each image's float values (a channel of it,
// channels.js) are tone-mapped (tonemap.js, the one place that does it) into
// a byte image at native resolution, only where tiles changed; panels then
// draw those byte images with one shared pan/zoom, so every panel shows the
// same part of the image. Redraws are batched: any number of tile updates
// cost one pass per animation frame. Tiles without data yet show a
// checkerboard, never black.
//
// Layouts: 'single' (A alone), 'side' (every render side by side), 'split'
// (A left of the split line, B right of it, in one panel) and 'diff' (A, the
// reference, and the false-colour difference of A against the reference).
import { toneMapRect, colorScalarRect } from './tonemap.js';
import { METRICS, differenceRect, summarize, meanRelativeError } from './metrics.js';
import { CHANNELS, channelRect, channelPixel } from './channels.js';
import { formatLinear } from './format.js';

const DIFF_STATS_INTERVAL_MS = 250;
// A change of the look (exposure, offset, gamma, curve, false-colour range)
// re-tone-maps every pixel of every image: at 1024^2 with two renders that was
// 25 ms a frame here (tests/bench viewer part), so an exposure drag ran at a
// third of the frame rate. From PREVIEW_MIN_PIXELS pixels over the images, a
// look change first tone-maps every PREVIEW_STRIDE-th pixel in each direction
// (a quarter of the work: what a panel that shows the image at zoom 1/2 or less
// draws anyway), and the full image follows in bands of rows, REFINE_MS of work
// per frame, once the look stops changing. Below it the whole image is cheaper
// than a frame: done at once, as before.
const PREVIEW_MIN_PIXELS = 1 << 19;
const PREVIEW_STRIDE = 2;
const REFINE_MS = 6;
const REFINE_ROWS = 32;
const MIN_ZOOM = 1 / 64;
const MAX_ZOOM = 256;
/** From this zoom (screen pixels per image pixel) on, values are printed inside the pixels. */
export const LABEL_ZOOM = 32;
const CHECKER = [[40, 40, 46], [58, 58, 64]];
const CHECKER_PX = 8;

export class Viewer {
  /**
   * @param {HTMLElement} container where the panels go
   * @param {object} [hooks] {onHover(px | null), onDiffStats(stats), onFrame(ms), onSplit(v), onView(view)}
   */
  constructor(container, hooks = {}) {
    this.container = container;
    this.hooks = hooks;
    this.images = null;
    this.layers = new Map(); // image name -> {canvas, ctx, pixels: ImageData, values: Float32Array | null, preview (lookChanged)}
    this.diff = null;
    this.panels = [];
    this.opts = {
      exposure: 0, offset: 0, gamma: 2.2, tonemap: 'srgb', range: [-10, 6], channel: 'rgb',
      layout: 'side', a: null, b: null, ref: null, metric: 'relative', split: 0.5,
    };
    this.notes = new Map(); // image name -> text shown while it has no data
    this.view = null; // {zoom, cx, cy}
    this.hover = null;
    this.labels = []; // pixel values printed in the last frame: [{panel, render, x, y, lines}]
    this.frameRequested = false;
    this.stats = { frames: 0, lastMs: 0, maxMs: 0, totalMs: 0, previews: 0 };
    this.previewMinPixels = PREVIEW_MIN_PIXELS; // the bench's baseline drag sets Infinity: no previews
    this.resizeObserver = new ResizeObserver(() => this.resizePanels());
  }

  /** Show a job's images (images.js JobImages), or nothing. */
  setImages(images) {
    this.images = images;
    this.layers.clear();
    this.diff = null;
    this.view = null;
    if (images) {
      const names = images.renderNames();
      this.opts.a = names[0] ?? null;
      this.opts.b = names[1] ?? names[0] ?? null;
      this.opts.ref = names[1] ?? names[0] ?? null;
      this.syncLayers();
    }
    this.layout();
  }

  /** A layer per image: after an image was added (the reference) or removed. */
  syncLayers() {
    const names = new Set(this.images?.names() ?? []);
    for (const name of this.layers.keys()) if (!names.has(name)) this.layers.delete(name);
    for (const name of names) {
      if (this.layers.has(name)) continue;
      const canvas = document.createElement('canvas');
      canvas.width = this.images.width;
      canvas.height = this.images.height;
      const ctx = canvas.getContext('2d');
      this.layers.set(name, { canvas, ctx, pixels: ctx.createImageData(this.images.width, this.images.height), values: null, preview: null });
      this.images.get(name).markAllDirty();
    }
    for (const k of ['a', 'b', 'ref']) if (!names.has(this.opts[k])) this.opts[k] = this.images?.renderNames()[0] ?? null;
    this.layout(false);
  }

  /** Change display options (see this.opts). A new layout fits the image to the new panels. */
  set(opts) {
    const before = { ...this.opts };
    Object.assign(this.opts, opts);
    const o = this.opts;
    const look = ['exposure', 'offset', 'gamma', 'tonemap'];
    if (o.channel !== before.channel) {
      for (const l of this.layers.values()) {
        l.values = null;
        l.preview = null; // its values are the old channel's: everything again, at full resolution
      }
      this.markAllDirty();
    } else if (look.some((k) => o[k] !== before[k]) || String(o.range) !== String(before.range)) this.lookChanged();
    if (o.layout !== before.layout) this.layout(true);
    else if (['a', 'b', 'ref', 'metric'].some((k) => o[k] !== before[k])) this.layout(false);
    else this.invalidate();
  }

  markAllDirty() {
    if (this.images) for (const name of this.images.names()) this.images.get(name).markAllDirty();
  }

  /** The look changed: every pixel again, through a preview when the images are large (PREVIEW_MIN_PIXELS). */
  lookChanged() {
    if (!this.images) return;
    let pixels = 0;
    for (const name of this.layers.keys()) pixels += this.images.get(name).width * this.images.get(name).height;
    if (pixels < this.previewMinPixels) {
      this.markAllDirty();
      return;
    }
    for (const layer of this.layers.values()) {
      layer.preview ??= makePreview(this.images.width, this.images.height);
      layer.preview.due = true;
      layer.preview.band = 0;
    }
  }

  /** Text shown over an image's panel while it has no data (null: none). */
  setNote(name, text) {
    if ((this.notes.get(name) ?? null) === (text ?? null)) return;
    if (text) this.notes.set(name, text);
    else this.notes.delete(name);
    this.updateNotes();
  }

  /** The images shown, panel by panel, for the current layout. */
  panelSpec() {
    if (!this.images) return [];
    const o = this.opts;
    if (o.layout === 'single') return [{ kind: 'image', render: o.a }];
    if (o.layout === 'split') return [{ kind: 'split', a: o.a, b: o.b }];
    if (o.layout === 'diff') {
      return [
        { kind: 'image', render: o.a },
        { kind: 'image', render: o.ref },
        { kind: 'diff', render: o.a, ref: o.ref },
      ];
    }
    return this.images.renderNames().map((render) => ({ kind: 'image', render }));
  }

  label(name) {
    return this.images?.reference?.name === name ? this.images.reference.label : name;
  }

  layout(refit = false) {
    if (refit) this.view = null;
    this.resizeObserver.disconnect();
    this.container.replaceChildren();
    this.panels = [];
    this.diff = null;
    for (const spec of this.panelSpec()) {
      const el = document.createElement('div');
      el.className = `panel panel-${spec.kind}`;
      el.dataset.kind = spec.kind;
      const canvas = document.createElement('canvas');
      canvas.className = 'panel-canvas';
      const label = document.createElement('div');
      label.className = 'panel-label';
      const note = document.createElement('div');
      note.className = 'panel-note';
      note.hidden = true;
      if (spec.kind === 'image') {
        el.dataset.render = spec.render;
        el.classList.toggle('is-a', this.opts.layout === 'side' && spec.render === this.opts.a);
        label.textContent = this.label(spec.render);
      } else if (spec.kind === 'split') {
        el.dataset.render = `${spec.a}|${spec.b}`;
        label.textContent = `${this.label(spec.a)}  ◀ split ▶  ${this.label(spec.b)}`;
      } else {
        el.dataset.render = spec.render;
        el.dataset.ref = spec.ref;
        label.textContent = `${METRICS[this.opts.metric].label}: ${this.label(spec.render)} vs ${this.label(spec.ref)}`;
        label.classList.add('diff-label');
        this.diff = this.makeDiff(spec.render, spec.ref);
      }
      el.append(canvas, label, note);
      this.container.append(el);
      const panel = { el, canvas, ctx: canvas.getContext('2d'), spec, label, note };
      this.attachInput(panel);
      this.panels.push(panel);
      this.resizeObserver.observe(el);
    }
    this.updateNotes();
    this.resizePanels();
  }

  updateNotes() {
    for (const p of this.panels) {
      const names = p.spec.kind === 'split' ? [p.spec.a, p.spec.b] : p.spec.kind === 'image' ? [p.spec.render] : [];
      const texts = names.filter((n) => !this.images?.get(n)?.hasData && this.notes.get(n))
        .map((n) => `${this.label(n)}: ${this.notes.get(n)}`);
      p.note.hidden = !texts.length;
      p.note.textContent = texts.join(' · ');
      p.el.dataset.waiting = String(texts.length > 0);
    }
  }

  makeDiff(a, ref) {
    const { width, height } = this.images;
    const canvas = document.createElement('canvas');
    canvas.width = width;
    canvas.height = height;
    const ctx = canvas.getContext('2d');
    return {
      a, ref, values: new Float32Array(width * height), canvas, ctx, pixels: ctx.createImageData(width, height),
      full: true, rects: [], stats: null, statsAt: 0, statsStale: true,
    };
  }

  resizePanels() {
    const dpr = window.devicePixelRatio || 1;
    for (const p of this.panels) {
      const r = p.el.getBoundingClientRect();
      const w = Math.max(1, Math.round(r.width * dpr));
      const h = Math.max(1, Math.round(r.height * dpr));
      if (p.canvas.width !== w || p.canvas.height !== h) {
        p.canvas.width = w;
        p.canvas.height = h;
      }
    }
    if (!this.view) this.fit();
    this.invalidate();
  }

  setView(view) {
    this.view = view;
    this.hooks.onView?.(view);
    this.invalidate();
  }

  /** Zoom so the whole image fits the panels, centred. */
  fit() {
    if (!this.images || !this.panels.length) return;
    const p = this.panels[0].canvas;
    const zoom = Math.min(p.width / this.images.width, p.height / this.images.height);
    this.setView({ zoom: zoom > 0 ? zoom : 1, cx: this.images.width / 2, cy: this.images.height / 2 });
  }

  /** One image pixel per screen pixel, around the current centre. */
  oneToOne() {
    if (!this.view) return;
    this.setView({ ...this.view, zoom: window.devicePixelRatio || 1 });
  }

  /** Zoom by a factor around the panels' centre. */
  zoomBy(f) {
    if (!this.view) return;
    this.setView({ ...this.view, zoom: clampZoom(this.view.zoom * f) });
  }

  /** Zoom level as screen (CSS) pixels per image pixel. */
  get zoom() {
    return this.view ? this.view.zoom / (window.devicePixelRatio || 1) : null;
  }

  /** Image pixel under a panel position (CSS pixels), or null. */
  pixelAt(panel, offsetX, offsetY) {
    if (!this.view || !this.images) return null;
    const dpr = window.devicePixelRatio || 1;
    const { zoom, cx, cy } = this.view;
    const x = Math.floor((offsetX * dpr - panel.canvas.width / 2) / zoom + cx);
    const y = Math.floor((offsetY * dpr - panel.canvas.height / 2) / zoom + cy);
    if (x < 0 || y < 0 || x >= this.images.width || y >= this.images.height) return null;
    return { x, y };
  }

  attachInput(panel) {
    const c = panel.canvas;
    let drag = null;
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      if (!this.view) return;
      const dpr = window.devicePixelRatio || 1;
      const { zoom, cx, cy } = this.view;
      const nz = clampZoom(zoom * Math.pow(2, -e.deltaY / 300));
      // Keep the image point under the cursor where it is.
      const mx = e.offsetX * dpr - c.width / 2;
      const my = e.offsetY * dpr - c.height / 2;
      this.setView({ zoom: nz, cx: mx / zoom + cx - mx / nz, cy: my / zoom + cy - my / nz });
    }, { passive: false });
    c.addEventListener('pointerdown', (e) => {
      const dpr = window.devicePixelRatio || 1;
      const onSplit = panel.spec.kind === 'split' && Math.abs(e.offsetX * dpr - this.opts.split * c.width) < 8 * dpr;
      drag = { x: e.clientX, y: e.clientY, split: onSplit };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener('pointermove', (e) => {
      const dpr = window.devicePixelRatio || 1;
      if (drag && this.view) {
        if (drag.split) {
          this.opts.split = Math.min(1, Math.max(0, (e.offsetX * dpr) / c.width));
          this.hooks.onSplit?.(this.opts.split);
          this.invalidate();
        } else {
          const { zoom, cx, cy } = this.view;
          this.setView({ zoom, cx: cx - ((e.clientX - drag.x) * dpr) / zoom, cy: cy - ((e.clientY - drag.y) * dpr) / zoom });
          drag.x = e.clientX;
          drag.y = e.clientY;
        }
      }
      this.setHover(this.pixelAt(panel, e.offsetX, e.offsetY));
    });
    c.addEventListener('pointerup', () => (drag = null));
    c.addEventListener('pointercancel', () => (drag = null));
    c.addEventListener('dblclick', () => this.fit());
  }

  setHover(px) {
    const same = px && this.hover && px.x === this.hover.x && px.y === this.hover.y;
    if (same || (!px && !this.hover)) return;
    this.hover = px;
    this.hooks.onHover?.(px);
    this.invalidate();
  }

  /** Something changed: redraw on the next animation frame (once). */
  invalidate() {
    if (this.frameRequested) return;
    this.frameRequested = true;
    requestAnimationFrame(() => {
      this.frameRequested = false;
      this.frame();
    });
  }

  frame() {
    const t0 = performance.now();
    if (this.images) {
      this.updateLayers();
      this.updatePreviews();
      this.updateDiff();
    }
    this.labels = [];
    this.panels.forEach((p, i) => this.drawPanel(p, i));
    const ms = performance.now() - t0;
    const s = this.stats;
    s.frames++;
    s.lastMs = ms;
    s.totalMs += ms;
    s.maxMs = Math.max(s.maxMs, ms);
    this.hooks.onFrame?.(ms);
  }

  // Tone-map the dirty rectangles of every image into its byte image, tile by
  // tile: a tile without data yet shows the checkerboard.
  updateLayers() {
    const o = this.opts;
    let noteChange = false;
    for (const [name, layer] of this.layers) {
      const img = this.images.get(name);
      const rects = img.takeDirty();
      if (!rects.length) continue;
      let src = img.rgb;
      if (o.channel !== 'rgb') {
        layer.values ??= new Float32Array(img.width * img.height * 3);
        src = layer.values;
      }
      for (const r of rects) {
        this.paintRect(layer, img, src, r, true);
        if (layer.preview && !layer.preview.due) this.paintPreview(layer, img, src, r);
      }
      if (this.diff && (name === this.diff.a || name === this.diff.ref)) this.diff.rects.push(...rects);
      noteChange ||= img.hasData && this.notes.has(name);
    }
    if (noteChange) this.updateNotes();
  }

  /**
   * Tone-map a rectangle of an image into its byte image, tile by tile where
   * some tile has no data yet (the checkerboard); fill: compute the channel's
   * values first (new data), else they are there already (a look change).
   */
  paintRect(layer, img, src, r, fill) {
    const o = this.opts;
    const tiles = img.tilesIn(r);
    const parts = tiles.every((t) => img.tileHasData(t)) ? [r] : tiles.map((t) => clip(img.tileRect(t), r));
    for (const [k, part] of parts.entries()) {
      if (parts.length > 1 && !img.tileHasData(tiles[k])) {
        paintChecker(layer.pixels.data, img.width, part);
        continue;
      }
      if (fill && src !== img.rgb) channelRect(img, o.channel, src, part);
      toneMapRect(src, img.width, layer.pixels.data, part, o);
    }
    layer.ctx.putImageData(layer.pixels, 0, 0, r.x, r.y, r.width, r.height);
  }

  /** Tone-map the preview's pixels of a rectangle of an image (every PREVIEW_STRIDE-th, from its values). */
  paintPreview(layer, img, src, r) {
    const p = layer.preview;
    const k = PREVIEW_STRIDE;
    const pr = previewRect(r);
    for (let y = pr.y; y < pr.y + pr.height; y++) {
      for (let x = pr.x; x < pr.x + pr.width; x++) {
        const i = 3 * (k * y * img.width + k * x);
        const j = 3 * (y * p.width + x);
        p.values[j] = src[i];
        p.values[j + 1] = src[i + 1];
        p.values[j + 2] = src[i + 2];
      }
    }
    toneMapRect(p.values, p.width, p.pixels.data, pr, this.opts);
    for (const t of img.tilesIn(r)) {
      if (img.tileHasData(t)) continue;
      paintChecker(p.pixels.data, p.width, previewRect(clip(img.tileRect(t), r)), CHECKER_PX / k);
    }
    p.ctx.putImageData(p.pixels, 0, 0, pr.x, pr.y, pr.width, pr.height);
  }

  // After a look change: the previews in the frame it happened, then the full
  // images in bands of rows, REFINE_MS of work per frame (lookChanged).
  updatePreviews() {
    let refining = false;
    const t0 = performance.now();
    for (const [name, layer] of this.layers) {
      const p = layer.preview;
      if (!p) continue;
      const img = this.images.get(name);
      const src = this.opts.channel === 'rgb' ? img.rgb : layer.values;
      if (p.due) {
        this.paintPreview(layer, img, src, { x: 0, y: 0, width: img.width, height: img.height });
        p.due = false;
        this.stats.previews = (this.stats.previews ?? 0) + 1;
        refining = true;
        continue;
      }
      while (p.band < img.height && performance.now() - t0 < REFINE_MS) {
        const rows = Math.min(REFINE_ROWS, img.height - p.band);
        this.paintRect(layer, img, src, { x: 0, y: p.band, width: img.width, height: rows }, false);
        p.band += rows;
      }
      if (p.band >= img.height) layer.preview = null;
      else refining = true;
    }
    if (refining) this.invalidate();
  }

  /** An image's byte image as drawn: its preview under the rows refined so far, while it has one. */
  drawLayer(ctx, layer) {
    const p = layer.preview;
    if (!p) {
      ctx.drawImage(layer.canvas, 0, 0);
      return;
    }
    ctx.drawImage(p.canvas, 0, 0, p.width * PREVIEW_STRIDE, p.height * PREVIEW_STRIDE);
    if (p.band > 0) ctx.drawImage(layer.canvas, 0, 0, layer.canvas.width, p.band, 0, 0, layer.canvas.width, p.band);
  }

  updateDiff() {
    const d = this.diff;
    if (!d) return;
    const A = this.images.get(d.a);
    const R = this.images.get(d.ref);
    const { width, height } = this.images;
    const metric = this.opts.metric;
    if (d.metric !== metric) {
      d.metric = metric;
      d.full = true;
    }
    const rects = d.full ? [{ x: 0, y: 0, width, height }] : d.rects;
    d.rects = [];
    d.full = false;
    if (rects.length) {
      for (const r of rects) differenceRect(A.rgb, R.rgb, width, d.values, r, metric);
      d.statsStale = true;
    }
    const now = performance.now();
    if (d.statsStale && (now - d.statsAt > DIFF_STATS_INTERVAL_MS || !d.stats)) {
      const s = summarize(sampleOf(d.values));
      const exact = summarizeExactMax(d.values);
      d.stats = {
        metric, a: d.a, ref: d.ref, signed: METRICS[metric].signed, mean: exact.mean, max: exact.max,
        range: s.p99 > 0 ? s.p99 : exact.max, meanRelativeError: meanRelativeError(A.rgb, R.rgb),
      };
      d.statsAt = now;
      d.statsStale = false;
      colorScalarRect(d.values, width, d.pixels.data, { x: 0, y: 0, width, height }, { max: d.stats.range, signed: d.stats.signed });
      d.ctx.putImageData(d.pixels, 0, 0);
      this.hooks.onDiffStats?.(d.stats);
    } else if (d.statsStale) {
      this.invalidate(); // colour it once the stats interval has passed
    }
  }

  drawPanel(p, index) {
    const { ctx, canvas } = p;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = '#1b1d21';
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (!this.images || !this.view) return;
    const { zoom, cx, cy } = this.view;
    const place = () => {
      ctx.setTransform(zoom, 0, 0, zoom, canvas.width / 2 - cx * zoom, canvas.height / 2 - cy * zoom);
      ctx.imageSmoothingEnabled = zoom < 1;
    };
    const spec = p.spec;
    let sx = null;
    if (spec.kind === 'image') {
      const layer = this.layers.get(spec.render);
      if (!layer) return;
      place();
      this.drawLayer(ctx, layer);
    } else if (spec.kind === 'diff') {
      if (!this.diff) return;
      place();
      ctx.drawImage(this.diff.canvas, 0, 0);
    } else if (spec.kind === 'split') {
      sx = Math.round(this.opts.split * canvas.width);
      for (const [layer, x0, x1] of [[this.layers.get(spec.a), 0, sx], [this.layers.get(spec.b), sx, canvas.width]]) {
        if (!layer || x1 <= x0) continue;
        ctx.save();
        ctx.setTransform(1, 0, 0, 1, 0, 0);
        ctx.beginPath();
        ctx.rect(x0, 0, x1 - x0, canvas.height);
        ctx.clip();
        place();
        this.drawLayer(ctx, layer);
        ctx.restore();
      }
    }
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    if (zoom >= LABEL_ZOOM * (window.devicePixelRatio || 1)) this.drawLabels(p, index, sx);
    if (sx !== null) {
      ctx.fillStyle = 'rgba(255, 255, 255, 0.85)';
      ctx.fillRect(sx - 1, 0, 2, canvas.height);
    }
    // Outline the hovered pixel once it is big enough to see.
    if (this.hover && zoom >= 4) {
      ctx.strokeStyle = 'rgba(255, 80, 80, 0.9)';
      ctx.lineWidth = 1;
      const x = (this.hover.x - cx) * zoom + canvas.width / 2;
      const y = (this.hover.y - cy) * zoom + canvas.height / 2;
      ctx.strokeRect(x + 0.5, y + 0.5, zoom - 1, zoom - 1);
    }
  }

  // Each visible pixel's values, printed inside it (black on bright pixels,
  // white on dark ones), the way tev does at high zoom.
  drawLabels(p, index, splitX) {
    const { ctx, canvas, spec } = p;
    const { zoom, cx, cy } = this.view;
    const x0 = Math.max(0, Math.floor(cx - canvas.width / 2 / zoom));
    const x1 = Math.min(this.images.width, Math.ceil(cx + canvas.width / 2 / zoom));
    const y0 = Math.max(0, Math.floor(cy - canvas.height / 2 / zoom));
    const y1 = Math.min(this.images.height, Math.ceil(cy + canvas.height / 2 / zoom));
    const size = Math.min(16, zoom / 4.5);
    ctx.font = `${size}px ui-monospace, monospace`;
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    for (let y = y0; y < y1; y++) {
      for (let x = x0; x < x1; x++) {
        const left = (x - cx) * zoom + canvas.width / 2;
        const top = (y - cy) * zoom + canvas.height / 2;
        let render = spec.render;
        if (spec.kind === 'split') render = left + zoom / 2 < splitX ? spec.a : spec.b;
        const values = spec.kind === 'diff' ? [this.diff.values[y * this.images.width + x]] : this.channelValues(render, x, y);
        if (!values) continue;
        const lines = values.map(formatLinear);
        const shown = spec.kind === 'diff' ? [128, 128, 128] : this.displayed(render, x, y);
        ctx.fillStyle = shown[0] * 0.2126 + shown[1] * 0.7152 + shown[2] * 0.0722 > 128 ? '#000' : '#fff';
        lines.forEach((t, k) => ctx.fillText(t, left + zoom / 2, top + zoom / 2 + (k - (lines.length - 1) / 2) * size * 1.15));
        this.labels.push({ panel: index, render: spec.kind === 'diff' ? 'difference' : render, x, y, lines });
      }
    }
  }

  /** Display bytes [r, g, b] of an image's tone-mapped layer at a pixel. */
  displayed(render, x, y) {
    const layer = this.layers.get(render);
    if (!layer || !this.images) return null;
    const i = 4 * (y * this.images.width + x);
    const d = layer.pixels.data;
    return [d[i], d[i + 1], d[i + 2]];
  }

  /** The shown channel's values of an image at a pixel (1 or 3 numbers), or null. */
  channelValues(render, x, y) {
    const img = this.images?.get(render);
    return img ? channelPixel(img, this.opts.channel, x, y) : null;
  }

  channelNames() {
    return CHANNELS[this.opts.channel].names;
  }

  /** The difference map's value at a pixel (null outside the diff layout). */
  diffValue(x, y) {
    if (!this.diff || !this.images) return null;
    return this.diff.values[y * this.images.width + x];
  }
}

function clampZoom(z) {
  return Math.min(MAX_ZOOM, Math.max(MIN_ZOOM, z));
}

function clip(a, b) {
  const x = Math.max(a.x, b.x);
  const y = Math.max(a.y, b.y);
  return { x, y, width: Math.min(a.x + a.width, b.x + b.width) - x, height: Math.min(a.y + a.height, b.y + b.height) - y };
}

/** The preview's pixels that cover an image rectangle (PREVIEW_STRIDE to one). */
function previewRect(r) {
  const k = PREVIEW_STRIDE;
  const x = Math.floor(r.x / k);
  const y = Math.floor(r.y / k);
  return { x, y, width: Math.ceil((r.x + r.width) / k) - x, height: Math.ceil((r.y + r.height) / k) - y };
}

function makePreview(width, height) {
  const canvas = document.createElement('canvas');
  canvas.width = Math.ceil(width / PREVIEW_STRIDE);
  canvas.height = Math.ceil(height / PREVIEW_STRIDE);
  const ctx = canvas.getContext('2d');
  return {
    canvas, ctx, width: canvas.width, height: canvas.height, pixels: ctx.createImageData(canvas.width, canvas.height),
    values: new Float32Array(canvas.width * canvas.height * 3), due: false, band: 0,
  };
}

function paintChecker(out, width, rect, cell = CHECKER_PX) {
  for (let y = rect.y; y < rect.y + rect.height; y++) {
    for (let x = rect.x, i = y * width + x; x < rect.x + rect.width; x++, i++) {
      const c = CHECKER[((x / cell) ^ (y / cell)) & 1];
      out[4 * i] = c[0];
      out[4 * i + 1] = c[1];
      out[4 * i + 2] = c[2];
      out[4 * i + 3] = 255;
    }
  }
}

// A strided sample of at most 65536 values: enough for a percentile.
function sampleOf(values, n = 65536) {
  if (values.length <= n) return values;
  const step = values.length / n;
  const out = new Float32Array(n);
  for (let i = 0; i < n; i++) out[i] = values[Math.floor(i * step)];
  return out;
}

function summarizeExactMax(values) {
  let sum = 0;
  let max = 0;
  for (let i = 0; i < values.length; i++) {
    sum += values[i];
    const m = Math.abs(values[i]);
    if (m > max) max = m;
  }
  return { mean: values.length ? sum / values.length : 0, max };
}
