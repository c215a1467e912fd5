// Convergence chart: every render's estimated relative error against elapsed
// time, both axes logarithmic (uPlot). Points come from the render's history
// and then from tile events; redraws are batched to a few per second.
import uPlot from 'uplot';

const COLORS = ['#4cc9f0', '#f77f00', '#90be6d', '#f94144', '#b5179e', '#f9c74f'];
const REDRAW_MS = 250;

/** Keep only points a log-log chart can place, sorted by time, one per time. */
export function cleanPoints(points) {
  const ok = points
    .filter((p) => p.elapsed_s > 0 && p.rel_error > 0 && Number.isFinite(p.elapsed_s) && Number.isFinite(p.rel_error))
    .sort((a, b) => a.elapsed_s - b.elapsed_s);
  const out = [];
  for (const p of ok) {
    if (out.length && out[out.length - 1].elapsed_s === p.elapsed_s) out[out.length - 1] = p;
    else out.push(p);
  }
  return out;
}

export class ConvergenceChart {
  constructor(container) {
    this.container = container;
    this.series = new Map(); // render -> points [{elapsed_s, rel_error, samples}]
    this.plot = null;
    this.timer = null;
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
  }

  /** Start over with these renders (names), each with its history points. */
  reset(renders) {
    this.series = new Map(renders.map((name) => [name, []]));
    this.build();
  }

  setHistory(render, points) {
    this.series.set(render, cleanPoints(points));
    this.schedule();
  }

  add(render, point) {
    const pts = this.series.get(render);
    if (!pts || !(point.elapsed_s > 0 && point.rel_error > 0)) return;
    const last = pts[pts.length - 1];
    // Tile events repeat the render's estimate until a pass completes: keep changes only.
    if (last && point.rel_error === last.rel_error) return;
    if (last && point.elapsed_s < last.elapsed_s) {
      this.series.set(render, cleanPoints([...pts, point]));
    } else if (last && point.elapsed_s === last.elapsed_s) {
      pts[pts.length - 1] = point;
    } else {
      pts.push(point);
    }
    this.schedule();
  }

  schedule() {
    if (this.timer) return;
    this.timer = setTimeout(() => {
      this.timer = null;
      this.update();
    }, REDRAW_MS);
  }

  build() {
    this.plot?.destroy();
    const names = [...this.series.keys()];
    const { width, height } = this.size();
    const opts = {
      width,
      height,
      title: 'Estimated relative error vs elapsed time',
      scales: {
        x: { time: false, distr: 3, log: 10 },
        y: { distr: 3, log: 10 },
      },
      axes: [
        { label: 'elapsed (s)', stroke: '#aab', grid: { stroke: '#333a' }, ticks: { stroke: '#333a' } },
        { label: 'rel. error', stroke: '#aab', grid: { stroke: '#333a' }, ticks: { stroke: '#333a' }, size: 60 },
      ],
      series: [
        { label: 'elapsed (s)', value: (u, v) => (v == null ? '–' : v.toPrecision(3)) },
        ...names.map((name, i) => ({
          label: name,
          stroke: COLORS[i % COLORS.length],
          width: 2,
          spanGaps: true,
          points: { show: true, size: 4 },
          value: (u, v) => (v == null ? '–' : v.toPrecision(3)),
        })),
      ],
      legend: { show: true },
    };
    this.plot = new uPlot(opts, this.data(), this.container);
    this.publish();
  }

  data() {
    const names = [...this.series.keys()];
    const tables = names.map((n) => {
      const pts = this.series.get(n);
      return [pts.map((p) => p.elapsed_s), pts.map((p) => p.rel_error)];
    });
    if (!tables.length) return [[]];
    return uPlot.join(tables);
  }

  update() {
    if (!this.plot) return;
    this.plot.setData(this.data());
    this.publish();
  }

  // Test and tooling hook: the curves' shape in data attributes.
  publish() {
    const summary = [...this.series].map(([name, pts]) => ({
      render: name,
      points: pts.length,
      first: pts.length ? pts[0].rel_error : null,
      last: pts.length ? pts[pts.length - 1].rel_error : null,
      first_s: pts.length ? pts[0].elapsed_s : null,
      last_s: pts.length ? pts[pts.length - 1].elapsed_s : null,
    }));
    this.container.dataset.series = JSON.stringify(summary);
    this.container.dataset.curves = String(summary.filter((s) => s.points > 0).length);
  }

  size() {
    const r = this.container.getBoundingClientRect();
    return { width: Math.max(200, Math.floor(r.width)), height: 220 };
  }

  resize() {
    if (this.plot) this.plot.setSize(this.size());
  }
}
