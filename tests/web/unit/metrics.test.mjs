import { test } from 'node:test';
import assert from 'node:assert/strict';
import { differenceMap, meanRelativeError, summarize, METRICS, RELATIVE_EPSILON } from '../../../web/js/metrics.js';

// Each metric written out again here, per channel, with the epsilon as a number:
// a metric that returns a constant, drops a channel or swaps its arguments fails.
const EXPECTED = {
  error: (a, b) => a - b,
  absolute: (a, b) => Math.abs(a - b),
  squared: (a, b) => (a - b) ** 2,
  relative: (a, b) => Math.abs(a - b) / (Math.abs(b) + 0.01),
  relative_squared: (a, b) => (a - b) ** 2 / (b ** 2 + 0.01),
};

// Shown to fail: with metrics.js's `relative` returning 0 (an image against itself
// stayed zero, as the one test here used to check), pixel 0 was 0 where 1.259 was due.
test('every metric of two different images is its formula per pixel, and of an image against itself zero', () => {
  const w = 10, h = 5;
  const a = Float32Array.from({ length: 3 * w * h }, (_, i) => Math.sin(i) * 4);
  const b = Float32Array.from({ length: 3 * w * h }, (_, i) => Math.cos(0.7 * i) * 3 + 0.5);
  assert.deepEqual(Object.keys(METRICS).sort(), Object.keys(EXPECTED).sort());
  for (const m of Object.keys(METRICS)) {
    const d = differenceMap(a, b, w, h, m);
    for (let p = 0; p < w * h; p++) {
      const want = [0, 1, 2].reduce((s, c) => s + EXPECTED[m](a[3 * p + c], b[3 * p + c]), 0) / 3;
      assert.ok(Math.abs(d[p] - want) <= 1e-6 * Math.max(1, Math.abs(want)), `${m} pixel ${p}: ${d[p]} vs ${want}`);
    }
    assert.ok(d.some((v) => v !== 0), m);
    assert.ok(differenceMap(a, a, w, h, m).every((v) => v === 0), m);
  }
  const mean = Array.from(a, (v, j) => EXPECTED.relative(v, b[j])).reduce((s, v) => s + v, 0) / a.length;
  assert.ok(Math.abs(meanRelativeError(a, b) - mean) < 1e-12 * mean, String(meanRelativeError(a, b)));
  assert.equal(meanRelativeError(a, a), 0);
});

test('metrics at a known pixel', () => {
  const a = new Float32Array([2, 2, 2]);
  const b = new Float32Array([1, 1, 1]);
  assert.equal(differenceMap(a, b, 1, 1, 'error')[0], 1);
  assert.equal(differenceMap(b, a, 1, 1, 'error')[0], -1);
  assert.equal(differenceMap(b, a, 1, 1, 'absolute')[0], 1);
  assert.equal(differenceMap(a, b, 1, 1, 'squared')[0], 1);
  assert.ok(Math.abs(differenceMap(a, b, 1, 1, 'relative')[0] - 1 / (1 + RELATIVE_EPSILON)) < 1e-7);
  assert.ok(Math.abs(differenceMap(a, b, 1, 1, 'relative_squared')[0] - 1 / (1 + RELATIVE_EPSILON)) < 1e-7);
  assert.ok(Math.abs(meanRelativeError(a, b) - 1 / (1 + RELATIVE_EPSILON)) < 1e-12);
});

test('a brighter copy has the relative error of its gain; NaN counts as zero', () => {
  const ref = Float32Array.from({ length: 300 }, (_, i) => 1 + (i % 7));
  const a = ref.map((v) => v * 1.7689); // 1.33^2
  const m = meanRelativeError(a, ref);
  assert.ok(m > 0.76 && m < 0.769, String(m));
  const n = new Float32Array([NaN, 0, 0]);
  assert.equal(differenceMap(n, new Float32Array(3), 1, 1, 'absolute')[0], 0);
});

test('summary: mean, max and the 99th percentile', () => {
  const v = Float32Array.from({ length: 1000 }, (_, i) => i / 1000);
  v[999] = 100;
  const s = summarize(v);
  assert.equal(s.max, 100);
  assert.ok(s.p99 < 1 && s.p99 > 0.98, String(s.p99));
  assert.deepEqual(summarize(new Float32Array(0)), { mean: 0, max: 0, p99: 0 });
});
