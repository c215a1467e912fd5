// Drawing: 2D canvases. Each render's float image is tone-mapped (tonemap.js,
// the one place that does it) into a byte image at native resolution, only
// where tiles changed; panels then draw those byte images with one shared
// pan/zoom, so every panel shows the same part of the image. Redraws are
// batched: any number of tile updates cost one pass per animation frame.
//
// Layouts: 'side' (every render side by side), 'split' (A left of the split
// line, B right of it, in one panel) and 'diff' (A, the reference, and the
// false-colour difference of A against the reference).
import { toneMapRect, colorScalarRect } from './tonemap.js';
import { METRICS, differenceRect, summarize, meanRelativeError } from './metrics.js';

const DIFF_STATS_INTERVAL_MS = 250;

export class Viewer {
  /**
   * @param {HTMLElement} container where the panels go
   * @param {object} [hooks] {onHover(x, y | null), onDiffStats(stats), onFrame(ms)}
   */
  constructor(container, hooks = {}) {
    this.container = container;
    this.hooks = hooks;
    this.images = null;
    this.layers = new Map(); // render -> {canvas, ctx, pixels: ImageData}
    this.diff = null; // {a, ref, metric, values, canvas, ctx, pixels, stats, statsAt}
    this.panels = [];
    this.opts = { exposure: 0, tonemap: 'srgb', layout: 'side', a: null, b: null, ref: null, metric: 'relative', split: 0.5 };
    this.view = null; // {zoom, cx, cy}
    this.hover = null;
    this.frameRequested = false;
    this.stats = { frames: 0, lastMs: 0, maxMs: 0, totalMs: 0 };
    this.resizeObserver = new ResizeObserver(() => this.resizePanels());
  }

  /** Show a job's images (images.js JobImages), or nothing. */
  setImages(images) {
    this.images = images;
    this.layers.clear();
    this.diff = null;
    this.view = null;
    if (images) {
      for (const name of images.names()) {
        const canvas = document.createElement('canvas');
        canvas.width = images.width;
        canvas.height = images.height;
        const ctx = canvas.getContext('2d');
        const pixels = ctx.createImageData(images.width, images.height);
        this.layers.set(name, { canvas, ctx, pixels });
        images.get(name).markAllDirty();
      }
      const names = images.names();
      this.opts.a = names[0] ?? null;
      this.opts.b = names[1] ?? names[0] ?? null;
      this.opts.ref = names[1] ?? names[0] ?? null;
    }
    this.layout();
  }

  /** Change display options: exposure, tonemap, layout, a, b, ref, metric, split. */
  set(opts) {
    const before = { ...this.opts };
    Object.assign(this.opts, opts);
    const o = this.opts;
    if (o.exposure !== before.exposure || o.tonemap !== before.tonemap) {
      if (this.images) for (const name of this.images.names()) this.images.get(name).markAllDirty();
    }
    const shown = ['layout', 'a', 'b', 'ref', 'metric'];
    if (shown.some((k) => o[k] !== before[k])) this.layout();
    else this.invalidate();
  }

  /** The render names shown, panel by panel, for the current layout. */
  panelSpec() {
    if (!this.images) return [];
    const o = this.opts;
    if (o.layout === 'split') return [{ kind: 'split', a: o.a, b: o.b }];
    if (o.layout === 'diff') {
      return [
        { kind: 'image', render: o.a },
        { kind: 'image', render: o.ref },
        { kind: 'diff', render: o.a, ref: o.ref },
      ];
    }
    return this.images.names().map((render) => ({ kind: 'image', render }));
  }

  layout() {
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
      if (spec.kind === 'image') {
        el.dataset.render = spec.render;
        label.textContent = spec.render;
      } else if (spec.kind === 'split') {
        el.dataset.render = `${spec.a}|${spec.b}`;
        label.textContent = `${spec.a}  ◀ split ▶  ${spec.b}`;
      } else {
        el.dataset.render = spec.render;
        el.dataset.ref = spec.ref;
        label.textContent = `${METRICS[this.opts.metric].label}: ${spec.render} vs ${spec.ref}`;
        label.classList.add('diff-label');
        this.diff = this.makeDiff(spec.render, spec.ref);
      }
      el.append(canvas, label);
      this.container.append(el);
      const panel = { el, canvas, ctx: canvas.getContext('2d'), spec, label };
      this.attachInput(panel);
      this.panels.push(panel);
      this.resizeObserver.observe(el);
    }
    this.resizePanels();
  }

  makeDiff(a, ref) {
    const { width, height } = this.images;
    const canvas = document.createElement('canvas');
    canvas.width = width;
    canvas.height = height;
    const ctx = canvas.getContext('2d');
    return {
      a,
      ref,
      values: new Float32Array(width * height),
      canvas,
      ctx,
      pixels: ctx.createImageData(width, height),
      full: true,
      rects: [],
      stats: null,
      statsAt: 0,
      statsStale: true,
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

  /** Zoom so the whole image fits the panels, centred. */
  fit() {
    if (!this.images || !this.panels.length) return;
    const p = this.panels[0].canvas;
    const zoom = Math.min(p.width / this.images.width, p.height / this.images.height);
    this.view = { zoom: zoom > 0 ? zoom : 1, cx: this.images.width / 2, cy: this.images.height / 2 };
    this.invalidate();
  }

  /** Image pixel under a panel position (CSS pixels), or null. */
  pixelAt(panel, offsetX, offsetY) {
    if (!this.view || !this.images) return null;
    const dpr = window.devicePixelRatio || 1;
    const { zoom, cx, cy } = this.view;
    const ix = (offsetX * dpr - panel.canvas.width / 2) / zoom + cx;
    const iy = (offsetY * dpr - panel.canvas.height / 2) / zoom + cy;
    const x = Math.floor(ix);
    const y = Math.floor(iy);
    if (x < 0 || y < 0 || x >= this.images.width || y >= this.images.height) return null;
    return { x, y };
  }

  /** Panel position (CSS pixels) of an image pixel's centre. */
  screenOf(panel, x, y) {
    const dpr = window.devicePixelRatio || 1;
    const { zoom, cx, cy } = this.view;
    return {
      left: ((x + 0.5 - cx) * zoom + panel.canvas.width / 2) / dpr,
      top: ((y + 0.5 - cy) * zoom + panel.canvas.height / 2) / dpr,
    };
  }

  attachInput(panel) {
    const c = panel.canvas;
    let drag = null;
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      if (!this.view) return;
      const dpr = window.devicePixelRatio || 1;
      const f = Math.pow(2, -e.deltaY / 300);
      const { zoom, cx, cy } = this.view;
      const nz = Math.min(64, Math.max(1 / 64, zoom * f));
      // Keep the image point under the cursor where it is.
      const mx = e.offsetX * dpr - c.width / 2;
      const my = e.offsetY * dpr - c.height / 2;
      const ix = mx / zoom + cx;
      const iy = my / zoom + cy;
      this.view = { zoom: nz, cx: ix - mx / nz, cy: iy - my / nz };
      this.invalidate();
    }, { passive: false });
    c.addEventListener('pointerdown', (e) => {
      const dpr = window.devicePixelRatio || 1;
      const splitX = this.opts.split * c.width;
      const onSplit = panel.spec.kind === 'split' && Math.abs(e.offsetX * dpr - splitX) < 8 * dpr;
      drag = { x: e.clientX, y: e.clientY, split: onSplit };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener('pointermove', (e) => {
      const dpr = window.devicePixelRatio || 1;
      if (drag && this.view) {
        if (drag.split) {
          this.opts.split = Math.min(1, Math.max(0, (e.offsetX * dpr) / c.width));
          this.hooks.onSplit?.(this.opts.split);
        } else {
          this.view.cx -= ((e.clientX - drag.x) * dpr) / this.view.zoom;
          this.view.cy -= ((e.clientY - drag.y) * dpr) / this.view.zoom;
          drag.x = e.clientX;
          drag.y = e.clientY;
        }
        this.invalidate();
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
      this.updateDiff();
    }
    for (const p of this.panels) this.drawPanel(p);
    const ms = performance.now() - t0;
    const s = this.stats;
    s.frames++;
    s.lastMs = ms;
    s.totalMs += ms;
    s.maxMs = Math.max(s.maxMs, ms);
    this.hooks.onFrame?.(ms);
  }

  // Tone-map the dirty rectangles of every render into its byte image.
  updateLayers() {
    const opts = { exposure: this.opts.exposure, tonemap: this.opts.tonemap };
    for (const [name, layer] of this.layers) {
      const img = this.images.get(name);
      const rects = img.takeDirty();
      if (!rects.length) continue;
      for (const r of rects) {
        toneMapRect(img.rgb, img.width, layer.pixels.data, r, opts);
        layer.ctx.putImageData(layer.pixels, 0, 0, r.x, r.y, r.width, r.height);
      }
      if (this.diff && (name === this.diff.a || name === this.diff.ref)) this.diff.rects.push(...rects);
    }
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
        metric,
        a: d.a,
        ref: d.ref,
        signed: METRICS[metric].signed,
        mean: exact.mean,
        max: exact.max,
        range: s.p99 > 0 ? s.p99 : exact.max,
        meanRelativeError: meanRelativeError(A.rgb, R.rgb),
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

  drawPanel(p) {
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
    if (spec.kind === 'image') {
      const layer = this.layers.get(spec.render);
      if (!layer) return;
      place();
      ctx.drawImage(layer.canvas, 0, 0);
    } else if (spec.kind === 'diff') {
      if (!this.diff) return;
      place();
      ctx.drawImage(this.diff.canvas, 0, 0);
    } else if (spec.kind === 'split') {
      const a = this.layers.get(spec.a);
      const b = this.layers.get(spec.b);
      const sx = Math.round(this.opts.split * canvas.width);
      for (const [layer, x0, x1] of [[a, 0, sx], [b, sx, canvas.width]]) {
        if (!layer || x1 <= x0) continue;
        ctx.save();
        ctx.setTransform(1, 0, 0, 1, 0, 0);
        ctx.beginPath();
        ctx.rect(x0, 0, x1 - x0, canvas.height);
        ctx.clip();
        place();
        ctx.drawImage(layer.canvas, 0, 0);
        ctx.restore();
      }
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.fillStyle = 'rgba(255, 255, 255, 0.85)';
      ctx.fillRect(sx - 1, 0, 2, canvas.height);
    }
    // Outline the hovered pixel once it is big enough to see.
    if (this.hover && zoom >= 4) {
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.strokeStyle = 'rgba(255, 80, 80, 0.9)';
      ctx.lineWidth = 1;
      const x = (this.hover.x - cx) * zoom + canvas.width / 2;
      const y = (this.hover.y - cy) * zoom + canvas.height / 2;
      ctx.strokeRect(x + 0.5, y + 0.5, zoom - 1, zoom - 1);
    }
  }

  /** Display bytes [r, g, b] of a render's tone-mapped image at a pixel. */
  displayed(render, x, y) {
    const layer = this.layers.get(render);
    if (!layer || !this.images) return null;
    const i = 4 * (y * this.images.width + x);
    const d = layer.pixels.data;
    return [d[i], d[i + 1], d[i + 2]];
  }

  /** The difference map's value at a pixel (null outside the diff layout). */
  diffValue(x, y) {
    if (!this.diff || !this.images) return null;
    return this.diff.values[y * this.images.width + x];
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
