import { test } from 'node:test';
import assert from 'node:assert/strict';
import { logLuminanceHistogram, MAX_STOPS } from '../../../web/js/histogram.js';

const grey = (vs) => Float32Array.from(vs.flatMap((v) => [v, v, v]));

test('bins by log2 luminance over whole stops; zero, negative and NaN apart', () => {
  const h = logLuminanceHistogram(grey([0.25, 0.3, 0.5, 0.99, 1, 0, -1, NaN]), 8, 8);
  assert.deepEqual([h.lo, h.hi], [-2, 0]);
  assert.equal(h.nonpositive, 3);
  // Four bins per stop: 0.25 -> 0, 0.3 -> floor(4 * 0.263) = 1, 0.5 -> 4, 0.99 -> 7, 1 (the top edge) -> 7.
  assert.deepEqual([...h.counts], [1, 1, 0, 0, 1, 0, 0, 2]);
});

test('the range is at most MAX_STOPS wide; darker values are counted below it', () => {
  const h = logLuminanceHistogram(grey([Math.pow(2, -40), 1, 2]), 3);
  assert.equal(h.hi, 1);
  assert.equal(h.lo, 1 - MAX_STOPS);
  assert.equal(h.below, 1);
  assert.equal(h.counts.reduce((a, b) => a + b, 0), 2);
});

test('an image of one value, or of none, still has a range', () => {
  assert.deepEqual([logLuminanceHistogram(grey([1, 1]), 2).lo, logLuminanceHistogram(grey([1, 1]), 2).hi], [0, 1]);
  assert.equal(logLuminanceHistogram(grey([0, 0]), 2).nonpositive, 2);
});

test('a large image is read at a stride, never more than MAX_PIXELS pixels', async () => {
  const { MAX_PIXELS } = await import('../../../web/js/histogram.js');
  const n = 3 * MAX_PIXELS + 5;
  const h = logLuminanceHistogram(new Float32Array(3 * n).fill(1), n);
  assert.equal(h.stride, 4);
  assert.equal(h.total, Math.ceil(n / 4));
  assert.equal(h.counts.reduce((a, b) => a + b, 0), h.total);
});
