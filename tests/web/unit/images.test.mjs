import { test } from 'node:test';
import assert from 'node:assert/strict';
import { RenderImage, JobImages, boundingRect } from '../../../web/js/images.js';

function tile(x, y, w, h, fn, extra = {}) {
  const R = new Float32Array(w * h), G = new Float32Array(w * h), B = new Float32Array(w * h);
  for (let j = 0; j < h; j++) for (let i = 0; i < w; i++) [R[j * w + i], G[j * w + i], B[j * w + i]] = fn(x + i, y + j);
  return { x, y, width: w, height: h, channels: { R, G, B }, ...extra };
}

test('a tile lands at its position, top row first', () => {
  const img = new RenderImage('pt', 10, 7, 4);
  assert.equal(img.tilesX, 3);
  assert.equal(img.tilesY, 2);
  assert.ok(img.applyTile(tile(4, 4, 4, 3, (x, y) => [x, y, x * y])));
  assert.deepEqual(img.pixel(5, 6), [5, 6, 30]);
  assert.deepEqual(img.pixel(3, 4), [0, 0, 0]);
  assert.equal(img.pixel(10, 0), null);
  assert.equal(img.tileIndexAt(5, 6), 4);
  assert.deepEqual(img.tileRect(5), { x: 8, y: 4, width: 2, height: 3 });
  assert.deepEqual(img.takeDirty(), [{ x: 4, y: 4, width: 4, height: 3 }]);
  assert.deepEqual(img.takeDirty(), []);
});

test('a full image updates every tile; rectangles past the edge are clipped', () => {
  const img = new RenderImage('pm', 10, 7, 4);
  img.applyTile(tile(0, 0, 10, 7, (x, y) => [1, 2, 3]));
  assert.deepEqual(img.pixel(9, 6), [1, 2, 3]);
  assert.equal(img.takeDirty().length, 6);
  assert.ok(img.applyTile(tile(8, 4, 4, 4, () => [9, 9, 9])));
  assert.deepEqual(img.pixel(9, 6), [9, 9, 9]);
  assert.ok(!img.applyTile(tile(20, 20, 4, 4, () => [1, 1, 1])));
});

test('an older response never overwrites a newer one', () => {
  const img = new RenderImage('pt', 8, 8, 4);
  img.applyTile(tile(0, 0, 8, 8, () => [5, 5, 5], { stamp: 10 }));
  assert.equal(img.applyTile(tile(0, 0, 4, 4, () => [1, 1, 1], { stamp: 3 })), false);
  assert.deepEqual(img.pixel(0, 0), [5, 5, 5]);
  assert.ok(img.applyTile(tile(4, 0, 4, 4, () => [7, 7, 7], { stamp: 11, samples: 64 })));
  assert.deepEqual(img.pixel(4, 0), [7, 7, 7]);
  assert.equal(img.tileSamples[1], 64);
});

test('many dirty rectangles collapse into their bounding box', () => {
  const img = new RenderImage('pt', 1024, 1024, 8);
  for (let t = 0; t < 100; t++) img.markDirty(img.tileRect(t));
  const d = img.takeDirty();
  assert.ok(d.length <= 64);
  assert.deepEqual(boundingRect([{ x: 1, y: 2, width: 3, height: 4 }, { x: 10, y: 0, width: 1, height: 1 }]), { x: 1, y: 0, width: 10, height: 6 });
});

test('JobImages holds one image per render', () => {
  const j = new JobImages({ id: 'j', width: 16, height: 8, tile_size: 8, renders: [{ name: 'pt' }, { name: 'pm' }] });
  assert.deepEqual(j.names(), ['pt', 'pm']);
  assert.equal(j.get('pm').rgb.length, 16 * 8 * 3);
});
