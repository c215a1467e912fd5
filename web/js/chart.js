// Convergence chart: every render's estimated relative error (the service's
// rel_error, the square root of its relMSE estimate) and, with an external
// reference loaded, the same quantity measured against it, sqrt(relMSE), over
// elapsed time or samples per pixel, both axes logarithmic
// (uPlot). The y axis spans the data, not whole decades, with 1-2-5 ticks so
// that the curves' slope is visible. Redraws are batched to a few per second.
import uPlot from '../node_modules/uplot/dist/uPlot.esm.js';

const COLORS = ['#4cc9f0', '#f77f00', '#90be6d', '#f94144', '#b5179e', '#f9c74f'];
const REDRAW_MS = 250;
export const X_AXES = Object.freeze({ elapsed_s: 'elapsed (s)', samples: 'samples per pixel' });

/** Keep only points a log-log chart can place (x and y > 0), sorted by x, one per x. */
export function cleanPoints(points, x = 'elapsed_s', y = 'rel_error') {
  const ok = points
    .filter((p) => p[x] > 0 && p[y] > 0 && Number.isFinite(p[x]) && Number.isFinite(p[y]))
    .sort((a, b) => a[x] - b[x]);
  const out = [];
  for (const p of ok) {
    if (out.length && out[out.length - 1][x] === p[x]) out[out.length - 1] = p;
    else out.push(p);
  }
  return out;
}

/**
 * Ticks of a log axis over [min, max]: 1-2-5 per decade, or 1..9 when that
 * gives fewer than 4, or decades on a long range; on a range too short for
 * any of them, evenly spaced round values.
 */
export function logTicks(min, max) {
  if (!(min > 0) || !(max > min)) return [];
  const within = (mults) => {
    const out = [];
    for (let e = Math.floor(Math.log10(min)); e <= Math.ceil(Math.log10(max)); e++) {
      for (const m of mults) {
        const v = Number((m * Math.pow(10, e)).toPrecision(12));
        if (v >= min * (1 - 1e-9) && v <= max * (1 + 1e-9)) out.push(v);
      }
    }
    return out;
  };
  const decades = within([1]);
  if (decades.length >= 8) return decades;
  const t125 = within([1, 2, 5]);
  if (t125.length >= 4 && t125.length <= 12) return t125;
  if (t125.length > 12) return decades;
  const t19 = within([1, 2, 3, 4, 5, 6, 7, 8, 9]);
  return t19.length >= 3 ? t19 : linearTicks(min, max);
}

function linearTicks(min, max) {
  const raw = (max - min) / 4;
  const unit = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * unit).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(min / step) * step; v <= max * (1 + 1e-9); v += step) out.push(Number(v.toPrecision(12)));
  return out;
}

const fmt = (v) => (v == null ? '–' : Number(v.toPrecision(3)).toString());

export class ConvergenceChart {
  constructor(container) {
    this.container = container;
    this.estimates = new Map(); // render -> points [{elapsed_s, samples, rel_error}]
    this.measured = new Map(); // render -> points [{elapsed_s, samples, measured}]
    this.x = 'elapsed_s';
    this.plot = null;
    this.shape = '';
    this.timer = null;
    this.yTicks = [];
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
  }

  /** Start over with these renders (names). */
  reset(renders) {
    this.estimates = new Map(renders.map((name) => [name, []]));
    this.measured = new Map();
    this.build();
  }

  setXAxis(x) {
    this.x = x;
    this.build();
  }

  setHistory(render, points) {
    this.estimates.set(render, cleanPoints(points, 'elapsed_s', 'rel_error'));
    this.schedule();
  }

  /** An estimate point of a tile event: {elapsed_s, samples, rel_error}. */
  add(render, point) {
    const pts = this.estimates.get(render);
    if (!pts || !(point.elapsed_s > 0 && point.rel_error > 0)) return;
    const last = pts[pts.length - 1];
    if (last && point.rel_error === last.rel_error) return; // keep changes only
    if (last && point.elapsed_s <= last.elapsed_s) this.estimates.set(render, cleanPoints([...pts, point]));
    else pts.push(point);
    this.schedule();
  }

  /** A measured point: {elapsed_s, samples, measured} (sqrt(relMSE) against the reference). */
  addMeasured(render, point) {
    if (!(point.measured > 0)) return;
    const pts = this.measured.get(render) ?? [];
    this.measured.set(render, cleanPoints([...pts, point], 'elapsed_s', 'measured'));
    this.schedule();
  }

  clearMeasured() {
    this.measured = new Map();
    this.schedule();
  }

  schedule() {
    if (this.timer) return;
    this.timer = setTimeout(() => {
      this.timer = null;
      this.update();
    }, REDRAW_MS);
  }

  /** The plotted series: [{render, kind, label, points, y}]. */
  seriesList() {
    const list = [];
    for (const [render, points] of this.estimates) {
      list.push({ render, kind: 'estimate', label: `${render} estimate`, points, y: 'rel_error' });
      const m = this.measured.get(render);
      if (m?.length) list.push({ render, kind: 'measured', label: `${render} measured`, points: m, y: 'measured' });
    }
    return list;
  }

  build() {
    this.plot?.destroy();
    const list = this.seriesList();
    const renders = [...this.estimates.keys()];
    this.shape = list.map((s) => s.label).join('|') + this.x;
    const { width, height } = this.size();
    const axis = { stroke: '#aab', grid: { stroke: '#333a' }, ticks: { stroke: '#333a' } };
    const opts = {
      width,
      height,
      title: `relative error √relMSE vs ${X_AXES[this.x]}: the service's estimate, and measured against the reference when one is loaded`,
      scales: {
        x: { time: false, distr: 3, log: 10 },
        y: { distr: 3, log: 10, range: (u, min, max) => padRange(min, max) },
      },
      axes: [
        { ...axis, label: X_AXES[this.x], splits: (u, i, min, max) => logTicks(min, max), filter: (u, splits) => splits,
          values: (u, ticks) => ticks.map(fmt) },
        {
          ...axis, label: 'relative error (√relMSE)', size: 64,
          splits: (u, i, min, max) => (this.yTicks = logTicks(min, max)),
          filter: (u, splits) => splits, // uPlot's log filter would keep decades only
          values: (u, ticks) => ticks.map(fmt),
        },
      ],
      series: [
        { label: X_AXES[this.x], value: (u, v) => fmt(v) },
        ...list.map((s) => {
          const color = COLORS[renders.indexOf(s.render) % COLORS.length];
          return {
            label: s.label, stroke: color, width: 2, spanGaps: true, dash: s.kind === 'measured' ? [6, 4] : undefined,
            points: { show: true, size: s.kind === 'measured' ? 6 : 4 }, value: (u, v) => fmt(v),
          };
        }),
      ],
      legend: { show: true },
    };
    this.plot = new uPlot(opts, this.data(list), this.container);
    this.publish(list);
  }

  data(list) {
    if (!list.length) return [[]];
    return uPlot.join(list.map((s) => {
      const pts = cleanPoints(s.points, this.x, s.y);
      return [pts.map((p) => p[this.x]), pts.map((p) => p[s.y])];
    }));
  }

  update() {
    if (!this.plot) return;
    const list = this.seriesList();
    if (list.map((s) => s.label).join('|') + this.x !== this.shape) {
      this.build();
      return;
    }
    this.plot.setData(this.data(list));
    this.publish(list);
  }

  // Test and tooling hook: the curves' shape in data attributes.
  publish(list) {
    const summary = list.map((s) => {
      const pts = cleanPoints(s.points, this.x, s.y);
      return {
        render: s.render, kind: s.kind, points: pts.length,
        first: pts.length ? pts[0][s.y] : null, last: pts.length ? pts[pts.length - 1][s.y] : null,
        first_x: pts.length ? pts[0][this.x] : null, last_x: pts.length ? pts[pts.length - 1][this.x] : null,
      };
    });
    this.container.dataset.series = JSON.stringify(summary);
    this.container.dataset.x = this.x;
    this.container.dataset.curves = String(summary.filter((s) => s.points > 0).length);
    requestAnimationFrame(() => (this.container.dataset.yTicks = JSON.stringify(this.yTicks)));
  }

  size() {
    const r = this.container.getBoundingClientRect();
    return { width: Math.max(200, Math.floor(r.width)), height: 240 };
  }

  resize() {
    if (this.plot) this.plot.setSize(this.size());
  }
}

/** The data's range with a little room, on a log scale. */
function padRange(min, max) {
  if (!(min > 0) || !(max > 0)) return [0.01, 1];
  if (min === max) return [min / 2, max * 2];
  const f = Math.pow(max / min, 0.06);
  return [min / f, max * f];
}
