import { test } from 'node:test';
import assert from 'node:assert/strict';
import { RenderImage } from '../../../web/js/images.js';
import { channelPixel, channelRect, hasChannel } from '../../../web/js/channels.js';
import { luminance } from '../../../web/js/tonemap.js';

function image() {
  const img = new RenderImage('pt', 2, 1, 2);
  const f = (...v) => Float32Array.from(v);
  img.applyTile({ x: 0, y: 0, width: 2, height: 1, channels: { R: f(1, 0), G: f(2, 0), B: f(4, 0) },
    extra: { VR: f(0.01, 0), VG: f(0.04, 0), VB: f(0.16, 0), S: f(32, 0), E: f(0.05, 0) } });
  return img;
}

test('each channel at a pixel', () => {
  const img = image();
  assert.deepEqual(channelPixel(img, 'rgb', 0, 0), [1, 2, 4]);
  assert.deepEqual(channelPixel(img, 'luminance', 0, 0), [luminance(1, 2, 4)]);
  assert.deepEqual(channelPixel(img, 'variance', 0, 0), [0.01, 0.04, 0.16].map(Math.fround));
  assert.deepEqual(channelPixel(img, 'samples', 0, 0), [32]);
  assert.deepEqual(channelPixel(img, 'error', 0, 0), [Math.fround(0.05)]);
  const rsd = channelPixel(img, 'rsd', 0, 0);
  [0.1, 0.1, 0.1].forEach((v, c) => assert.ok(Math.abs(rsd[c] - v) < 1e-6, `${rsd}`));
  assert.deepEqual(channelPixel(img, 'rsd', 1, 0), [0, 0, 0], 'a black pixel has no relative deviation');
  assert.equal(channelPixel(img, 'rgb', 2, 0), null);
});

test('channel rectangles lay scalars out three times; a missing channel is zero', () => {
  const img = image();
  const out = new Float32Array(6).fill(9);
  channelRect(img, 'samples', out, { x: 0, y: 0, width: 2, height: 1 });
  assert.deepEqual([...out], [32, 32, 32, 0, 0, 0]);
  channelRect(img, 'error', out, { x: 0, y: 0, width: 2, height: 1 });
  assert.deepEqual([...out], [0.05, 0.05, 0.05, 0, 0, 0].map(Math.fround));
  const bare = new RenderImage('ref', 2, 1, 2);
  assert.equal(hasChannel(bare, 'variance'), false);
  assert.equal(hasChannel(bare, 'error'), false);
  assert.equal(channelPixel(bare, 'variance', 0, 0), null);
  channelRect(bare, 'variance', out.fill(9), { x: 0, y: 0, width: 2, height: 1 });
  assert.deepEqual([...out], [0, 0, 0, 0, 0, 0]);
});
