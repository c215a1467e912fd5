// The viewer under load: two renders of size² pixels are announced tile
// updates at `rate` tiles per second for `seconds`, and take them through the
// same tile feed, decode workers, image store and drawing as a live job (only
// the HTTP fetch is replaced: every tile is the same EXR, placed where the
// announcement says), and both histograms are recomputed every 500 ms, as
// the job view does. Then the exposure slider is dragged: a full re-tone-map
// every frame. Reports frame times as JSON in #result.
import { JobImages } from './images.js';
import { logLuminanceHistogram } from './histogram.js';
import { Viewer } from './draw.js';
import { toneMapRect } from './tonemap.js';
import { DecoderPool } from './decode.js';
import { TileFeed } from './tiles.js';

const q = new URLSearchParams(location.search);
const size = Number(q.get('size') ?? 1024);
const tile = Number(q.get('tile') ?? 32);
const rate = Number(q.get('rate') ?? 400);
const seconds = Number(q.get('seconds') ?? 5);
const exrUrl = q.get('exr');

function percentile(xs, p) {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : 0;
}

// Frame intervals and long main-thread tasks while `fn` runs.
async function measure(fn) {
  const intervals = [];
  let last = performance.now();
  let running = true;
  const tick = (t) => {
    intervals.push(t - last);
    last = t;
    if (running) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  const longTasks = [];
  const obs = new PerformanceObserver((list) => longTasks.push(...list.getEntries().map((e) => e.duration)));
  try {
    obs.observe({ type: 'longtask', buffered: false });
  } catch {
    /* not supported */
  }
  await fn();
  running = false;
  obs.disconnect();
  intervals.shift();
  return {
    frames: intervals.length,
    frame_interval_ms: { mean: intervals.reduce((a, b) => a + b, 0) / Math.max(1, intervals.length), p95: percentile(intervals, 0.95), max: Math.max(0, ...intervals) },
    long_tasks: longTasks.length,
    longest_task_ms: Math.max(0, ...longTasks),
  };
}

async function run() {
  const job = { id: 'bench', width: size, height: size, tile_size: tile, renders: [{ name: 'pt' }, { name: 'pm' }] };
  const images = new JobImages(job);
  const viewer = new Viewer(document.getElementById('panels'));
  viewer.setImages(images);
  viewer.fit();
  const pool = new DecoderPool();
  await pool.started;
  const exr = exrUrl ? await (await fetch(exrUrl)).arrayBuffer() : null;
  const tilesX = Math.ceil(size / tile);
  const total = tilesX * tilesX;
  const synthetic = (w, h) => {
    const n = w * h;
    const v = Math.random();
    return { width: w, height: h, channels: { R: new Float32Array(n).fill(v), G: new Float32Array(n).fill(v / 2), B: new Float32Array(n).fill(v / 4) } };
  };
  let decodeMs = 0;
  let decodes = 0;
  const feed = new TileFeed({
    images,
    fetchTile: async (render, index) => ({ index, buffer: exr?.slice(0) }),
    fetchFull: async () => ({ full: true }),
    decode: async ({ index, buffer, full }) => {
      if (full) return { x: 0, y: 0, ...synthetic(size, size) };
      const d0 = performance.now();
      const u = buffer ? await pool.decode(buffer) : synthetic(tile, tile);
      decodeMs += performance.now() - d0;
      decodes++;
      return { ...u, x: (index % tilesX) * tile, y: Math.floor(index / tilesX) * tile };
    },
    onApplied: () => viewer.invalidate(),
  });
  // The job view recomputes the histograms at most every 500 ms (ui/controls.js).
  let histograms = 0;
  let histogramMs = 0;
  const histogramTimer = setInterval(() => {
    const t0 = performance.now();
    for (const name of images.names()) logLuminanceHistogram(images.get(name).rgb, size * size);
    histogramMs += performance.now() - t0;
    histograms++;
  }, 500);
  let sent = 0;
  const updates = async () => {
    const t0 = performance.now();
    while (performance.now() - t0 < seconds * 1000) {
      const due = Math.floor(((performance.now() - t0) / 1000) * rate);
      for (; sent < due; sent++) {
        feed.announce({ render: sent % 2 ? 'pm' : 'pt', index: Math.floor(sent / 2) % total });
      }
      await new Promise((r) => setTimeout(r, 4));
    }
    await feed.idle();
  };
  const live = await measure(updates);
  const liveDraw = { ...viewer.stats };
  viewer.stats = { frames: 0, lastMs: 0, maxMs: 0, totalMs: 0, previews: 0 };
  const dragExposure = async () => {
    const t0 = performance.now();
    let e = 0;
    while (performance.now() - t0 < 2000) {
      e = (e + 0.1) % 4;
      viewer.set({ exposure: e - 2 });
      await new Promise((r) => requestAnimationFrame(r));
    }
  };
  const drag = await measure(dragExposure);
  const dragDraw = drawStats(viewer.stats);
  clearInterval(histogramTimer);
  const settled = await settle(viewer, images);
  // Baseline of the drag, same page and images: every frame a full re-tone-map (no previews).
  viewer.previewMinPixels = Infinity;
  viewer.stats = { frames: 0, lastMs: 0, maxMs: 0, totalMs: 0, previews: 0 };
  const dragFull = await measure(dragExposure);
  // Nothing lost: every tile announced holds data (announcement k goes to pt when k is even).
  const announcedTiles = [Math.ceil(sent / 2), Math.floor(sent / 2)].map((n) => Math.min(total, n));
  const tilesWithData = images.names().map((n) => images.get(n).tileStamps.filter((s) => s >= 0).length);
  const result = {
    announced_tiles: announcedTiles, tiles_with_data: tilesWithData,
    size, tile, rate, seconds, decoder: pool.mode, exr: Boolean(exr),
    histograms, histogram_ms_mean: histograms ? histogramMs / histograms : null,
    announced: sent, ...feed.stats,
    decode_ms_mean: decodes ? decodeMs / decodes : null,
    live: { ...live, draw_ms: { frames: liveDraw.frames, mean: liveDraw.totalMs / Math.max(1, liveDraw.frames), max: liveDraw.maxMs } },
    exposure_drag: { ...drag, draw_ms: dragDraw },
    exposure_drag_full: { ...dragFull, draw_ms: drawStats(viewer.stats) },
    settled,
  };
  const el = document.getElementById('result');
  el.textContent = JSON.stringify(result, null, 2);
  el.dataset.result = JSON.stringify(result);
}

function drawStats(stats) {
  return { frames: stats.frames, mean: stats.totalMs / Math.max(1, stats.frames), max: stats.maxMs, previews: stats.previews ?? 0 };
}

// Once the drag stops, the previews (draw.js lookChanged) give way to the full
// images: every byte of every tile with data is what one full tone map at the
// final look makes. Waits at most 5 s of frames for the previews to go.
async function settle(viewer, images) {
  const t0 = performance.now();
  const previewing = () => [...viewer.layers.values()].some((l) => l.preview);
  while (previewing() && performance.now() - t0 < 5000) await new Promise((r) => requestAnimationFrame(r));
  let mismatched = 0;
  let compared = 0;
  for (const name of images.names()) {
    const img = images.get(name);
    const want = new Uint8ClampedArray(img.width * img.height * 4);
    const full = { x: 0, y: 0, width: img.width, height: img.height };
    toneMapRect(img.rgb, img.width, want, full, viewer.opts);
    const have = viewer.layers.get(name).pixels.data;
    for (let t = 0; t < img.tileStamps.length; t++) {
      if (!img.tileHasData(t)) continue;
      const r = img.tileRect(t);
      for (let y = r.y; y < r.y + r.height; y++) {
        for (let i = 4 * (y * img.width + r.x); i < 4 * (y * img.width + r.x + r.width); i++, compared++) {
          if (have[i] !== want[i]) mismatched++;
        }
      }
    }
  }
  return { previews_left: previewing(), settle_ms: performance.now() - t0, compared_bytes: compared, mismatched_bytes: mismatched };
}

run().catch((err) => {
  const el = document.getElementById('result');
  el.textContent = `bench failed: ${err.message}`;
  el.dataset.result = JSON.stringify({ error: String(err.message) });
});
