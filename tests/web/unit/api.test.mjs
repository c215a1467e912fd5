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
