import { test } from 'node:test';
import assert from 'node:assert/strict';
import { JobImages } from '../../../web/js/images.js';
import { TileFeed } from '../../../web/js/tiles.js';

const job = { id: 'j', width: 64, height: 64, tile_size: 16, renders: [{ name: 'pt' }, { name: 'pm' }] };

// A fake service: a fetch "returns" the value the image holds at fetch time.
function harness(opts = {}) {
  const images = new JobImages(job);
  const log = [];
  let inFlight = 0, maxInFlight = 0;
  const gates = [];
  const gate = () => new Promise((resolve) => gates.push(resolve));
  const value = { pt: 1, pm: 1 };
  const rect = (render, index) => images.get(render).tileRect(index);
  const fill = (r, v) => {
    const n = r.width * r.height;
    return { ...r, channels: { R: new Float32Array(n).fill(v), G: new Float32Array(n).fill(v), B: new Float32Array(n).fill(v) } };
  };
  const feed = new TileFeed({
    images,
    maxInFlight: opts.maxInFlight ?? 2,
    fullThreshold: opts.fullThreshold,
    fetchTile: async (render, index) => {
      log.push(['tile', render, index]);
      const v = value[render];
      inFlight++; maxInFlight = Math.max(maxInFlight, inFlight);
      if (opts.gated) await gate();
      inFlight--;
      return { r: rect(render, index), v };
    },
    fetchFull: async (render) => {
      log.push(['full', render]);
      const v = value[render];
      inFlight++; maxInFlight = Math.max(maxInFlight, inFlight);
      if (opts.gated) await gate();
      inFlight--;
      return { r: { x: 0, y: 0, width: 64, height: 64 }, v };
    },
    decode: async ({ r, v }) => fill(r, v),
  });
  return { images, feed, log, value, gates, stats: () => ({ maxInFlight }) };
}

test('repeated announcements of one tile coalesce', async () => {
  const h = harness({ gated: true, maxInFlight: 1 });
  h.feed.announce({ render: 'pt', index: 0 }); // starts at once
  for (let k = 0; k < 5; k++) h.feed.announce({ render: 'pt', index: 3 });
  while (h.gates.length) { h.gates.shift()(); await new Promise((r) => setTimeout(r, 0)); }
  await h.feed.idle();
  assert.deepEqual(h.log, [['tile', 'pt', 0], ['tile', 'pt', 3]]);
});

test('fetches stay within the in-flight bound, round-robin over renders', async () => {
  const h = harness({ gated: true, maxInFlight: 2, fullThreshold: 100 });
  for (let i = 0; i < 6; i++) { h.feed.announce({ render: 'pt', index: i }); h.feed.announce({ render: 'pm', index: i }); }
  for (let k = 0; k < 100 && (h.gates.length || h.feed.busy); k++) {
    h.gates.shift()?.();
    await new Promise((r) => setTimeout(r, 0));
  }
  await h.feed.idle();
  assert.equal(h.stats().maxInFlight, 2);
  assert.equal(h.log.length, 12);
  assert.deepEqual(h.log.slice(0, 2).map((l) => l[1]).sort(), ['pm', 'pt']);
  assert.deepEqual(h.images.get('pm').pixel(0, 0), [1, 1, 1]);
});

test('past the threshold one full fetch replaces the tile fetches', async () => {
  const h = harness({ maxInFlight: 1, fullThreshold: 3 });
  for (let i = 0; i < 10; i++) h.feed.announce({ render: 'pt', index: i });
  await h.feed.idle();
  const full = h.log.filter((l) => l[0] === 'full');
  assert.equal(full.length, 1);
  assert.ok(h.log.length <= 5, JSON.stringify(h.log));
  assert.equal(h.feed.stats.fullFetches, 1);
});

test('a slow older tile response does not overwrite a newer full image', async () => {
  const images = new JobImages(job);
  const order = [];
  let releaseTile;
  const fill = (r, v) => {
    const n = r.width * r.height;
    return { ...r, channels: { R: new Float32Array(n).fill(v), G: new Float32Array(n).fill(v), B: new Float32Array(n).fill(v) } };
  };
  const feed = new TileFeed({
    images,
    maxInFlight: 4,
    fetchTile: (render, index) => new Promise((resolve) => (releaseTile = () => resolve(fill(images.get(render).tileRect(index), 1)))),
    fetchFull: async () => fill({ x: 0, y: 0, width: 64, height: 64 }, 2),
    decode: async (u) => u,
    onApplied: (render) => order.push(render),
  });
  feed.announce({ render: 'pt', index: 0 }); // starts, answers later with older data
  await new Promise((r) => setTimeout(r, 0));
  feed.refresh('pt'); // starts beside the tile fetch and answers first, with newer data
  await new Promise((r) => setTimeout(r, 10));
  releaseTile();
  await feed.idle();
  assert.deepEqual(images.get('pt').pixel(0, 0), [2, 2, 2]);
  assert.equal(feed.stats.dropped, 1);
});

test('errors are reported and do not stop the feed; close aborts', async () => {
  const images = new JobImages(job);
  const errors = [];
  let n = 0;
  const feed = new TileFeed({
    images,
    fetchTile: async () => { if (n++ === 0) throw new Error('boom'); return 'ok'; },
    fetchFull: async () => 'ok',
    decode: async () => ({ x: 0, y: 0, width: 1, height: 1, channels: { R: [1], G: [1], B: [1] } }),
    onError: (e) => errors.push(e.message),
  });
  feed.announce({ render: 'pt', index: 0 });
  feed.announce({ render: 'pt', index: 1 });
  await feed.idle();
  assert.deepEqual(errors, ['boom']);
  assert.equal(feed.stats.applied, 1);
  feed.close();
  feed.announce({ render: 'pt', index: 2 });
  assert.equal(feed.busy, false);
});
