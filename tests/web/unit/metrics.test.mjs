import { test } from 'node:test';
import assert from 'node:assert/strict';
import { differenceMap, meanRelativeError, summarize, METRICS, RELATIVE_EPSILON } from '../../../web/js/metrics.js';

test('an image against itself is zero under every metric', () => {
  const rgb = Float32Array.from({ length: 3 * 50 }, (_, i) => Math.sin(i) * 4);
  for (const m of Object.keys(METRICS)) {
    const d = differenceMap(rgb, rgb, 10, 5, m);
    assert.ok(d.every((v) => v === 0), m);
  }
  assert.equal(meanRelativeError(rgb, rgb), 0);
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
