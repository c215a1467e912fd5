import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseErrorBody, apiUrl, urls, ApiError } from '../../../web/js/api.js';
import { formatLinear } from '../../../web/js/format.js';
import { cleanPoints } from '../../../web/js/chart.js';

test("the service's field errors are shown as they are", () => {
  const e = parseErrorBody(422, { detail: { field: 'scene.shapes[0].material.dielectric.ior', message: 'must be > 0' } });
  assert.ok(e instanceof ApiError);
  assert.equal(e.message, 'scene.shapes[0].material.dielectric.ior: must be > 0');
  assert.equal(e.field, 'scene.shapes[0].material.dielectric.ior');
  assert.equal(parseErrorBody(404, { detail: 'job not found' }).message, 'job not found');
  const v = parseErrorBody(422, { detail: [{ loc: ['body', 'renders', 0, 'spp'], msg: 'Input should be greater than 0' }] });
  assert.equal(v.message, 'renders[0].spp: Input should be greater than 0');
  assert.equal(parseErrorBody(502, '').message, 'HTTP 502');
  assert.equal(parseErrorBody(500, 'Internal Server Error').message, 'Internal Server Error');
});

test('URLs are relative to the page, so the viewer works under a prefix', () => {
  assert.equal(apiUrl('jobs', 'http://h:1/'), 'http://h:1/api/v1/jobs');
  assert.equal(apiUrl('jobs', 'http://h:1/snell/'), 'http://h:1/snell/api/v1/jobs');
  const base = globalThis.document;
  assert.equal(base, undefined);
  assert.match(urls.tileExr('a b', 'pt', 7), /\/api\/v1\/jobs\/a%20b\/renders\/pt\/tiles\/7\.exr$/);
  assert.match(urls.renderExr('j', 'pm'), /\/api\/v1\/jobs\/j\/renders\/pm\.exr$/);
});

test('linear values show four significant digits', () => {
  assert.equal(formatLinear(0), '0');
  assert.equal(formatLinear(0.123456), '0.1235');
  assert.equal(formatLinear(12.3456), '12.35');
  assert.equal(formatLinear(1.5e-5), '1.500e-5');
  assert.equal(formatLinear(NaN), 'NaN');
  assert.equal(formatLinear(-Infinity), '-Inf');
});

test('chart points: only what a log-log chart can place, in time order', () => {
  const pts = cleanPoints([
    { elapsed_s: 2, rel_error: 0.1 }, { elapsed_s: 0, rel_error: 1 }, { elapsed_s: 1, rel_error: null },
    { elapsed_s: 1, rel_error: 0.5 }, { elapsed_s: 2, rel_error: 0.09 }, { elapsed_s: 3, rel_error: 0 },
  ]);
  assert.deepEqual(pts.map((p) => [p.elapsed_s, p.rel_error]), [[1, 0.5], [2, 0.09]]);
});

test('chart ticks: 1-2-5 within the data, finer on a short range, decades on a long one', async () => {
  const { logTicks } = await import('../../../web/js/chart.js');
  assert.deepEqual(logTicks(0.0015, 0.012), [0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.01]);
  assert.deepEqual(logTicks(0.01, 1), [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1]);
  assert.deepEqual(logTicks(1e-8, 1), [1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1]);
  assert.deepEqual(logTicks(0, 1), []);
});

test('statuses come from the schema, with the final ones', async () => {
  const { setStatuses, isFinal, statuses } = await import('../../../web/js/status.js');
  assert.throws(() => setStatuses({ components: { schemas: {} } }), /JobStatus/);
  setStatuses({ components: { schemas: { JobStatus: { enum: ['a', 'b', 'c'], 'x-final': ['c'] } } } });
  assert.deepEqual(statuses(), ['a', 'b', 'c']);
  assert.equal(isFinal('c'), true);
  assert.equal(isFinal('a'), false);
});

test('measured relMSE is the service estimate\'s quantity: channel average, eps 1e-2', async () => {
  const { relMse } = await import('../../../web/js/metrics.js');
  const a = new Float32Array([1, 1, 1, 0.5, 0.5, 0.5]);
  const r = new Float32Array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5]);
  assert.ok(Math.abs(relMse(a, r) - (0.25 / (0.25 + 0.01)) / 2) < 1e-12);
  assert.equal(relMse(r, r), 0);
});

test('a range too short for 1..9 ticks gets evenly spaced round ones', async () => {
  const { logTicks } = await import('../../../web/js/chart.js');
  assert.deepEqual(logTicks(0.131, 0.162), [0.14, 0.15, 0.16]);
  assert.ok(logTicks(0.1001, 0.1003).length >= 2);
});
