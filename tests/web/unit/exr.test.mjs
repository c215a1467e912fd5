// Needs SNELL_TEST_EXR: a file tests/web/test_unit_js.py writes with OpenImageIO
// (64x48 at data window (32, 16) of a 128x128 display window; R = x, G = y,
// B = 0.25, variance.R/G/B = x/1000, y/1000, 0.5, samples = x + y and error = (x - y) / 64).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { EXRLoader } from '../../../web/node_modules/three/examples/jsm/loaders/EXRLoader.js';
import { FloatType } from '../../../web/node_modules/three/build/three.core.js';
import { makeDecoder, rewriteImports, extraChannelsAsRgba } from '../../../web/js/exr.js';
import { workerSource } from '../../../web/js/decode.js';

const path = process.env.SNELL_TEST_EXR;
const decode = makeDecoder(EXRLoader, FloatType);
const load = () => {
  const buf = readFileSync(path);
  return buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
};

test('an EXR tile decodes to its data window, top row first', { skip: !path && 'SNELL_TEST_EXR not set' }, () => {
  const u = decode(load());
  assert.deepEqual([u.x, u.y, u.width, u.height, u.fullWidth, u.fullHeight], [32, 16, 64, 48, 128, 128]);
  assert.ok(u.names.includes('samples') && u.names.includes('variance.R'));
  assert.equal(u.extra, undefined, 'no extra channels unless asked');
  for (const [i, j] of [[0, 0], [63, 0], [0, 47], [17, 29]]) {
    const k = j * 64 + i;
    assert.equal(u.channels.R[k], 32 + i, `R at ${i},${j}`);
    assert.equal(u.channels.G[k], 16 + j, `G at ${i},${j}`);
    assert.equal(u.channels.B[k], 0.25);
  }
});

test('the variance and sample channels decode through the same loader', { skip: !path && 'SNELL_TEST_EXR not set' }, () => {
  const u = decode(load(), { extras: true });
  for (const [i, j] of [[0, 0], [63, 0], [0, 47], [17, 29]]) {
    const k = j * 64 + i;
    assert.equal(u.channels.R[k], 32 + i, 'R is still R');
    assert.equal(u.extra.VR[k], Math.fround((32 + i) / 1000), `variance.R at ${i},${j}`);
    assert.equal(u.extra.VG[k], Math.fround((16 + j) / 1000), `variance.G at ${i},${j}`);
    assert.equal(u.extra.VB[k], 0.5);
    assert.equal(u.extra.S[k], 32 + i + 16 + j, `samples at ${i},${j}`);
    assert.equal(u.extra.E[k], Math.fround((32 + i - 16 - j) / 64), `error at ${i},${j}`);
  }
});

test('a file without the extra channels, or not an EXR, is not rewritten', () => {
  assert.equal(extraChannelsAsRgba(new Uint8Array([1, 2, 3, 4, 5, 6, 7, 8, 9]).buffer), null);
  assert.equal(extraChannelsAsRgba(new ArrayBuffer(4)), null);
});

test("the worker's import rewrite resolves every import of three's EXRLoader", () => {
  const require = createRequire(import.meta.url);
  const file = require.resolve('../../../web/node_modules/three/examples/jsm/loaders/EXRLoader.js');
  const src = readFileSync(file, 'utf8');
  const base = 'http://h/node_modules/three/examples/jsm/loaders/EXRLoader.js';
  const out = rewriteImports(src, base, { three: 'http://h/node_modules/three/build/three.core.js' });
  assert.match(out, /from 'http:\/\/h\/node_modules\/three\/build\/three\.core\.js'/);
  assert.match(out, /from 'http:\/\/h\/node_modules\/three\/examples\/jsm\/libs\/fflate\.module\.js'/);
  // No static import is left that a blob: URL could not resolve.
  assert.doesNotMatch(out.replace(/^\s*(\/\/|\*).*$/gm, ''), /^(import|export)\b[^;]*?from\s*['"](?!http)/m);
  assert.throws(() => rewriteImports("import x from 'nope';", base, {}), /nope/);
});

test("the worker module imports only absolute URLs, and EXRLoader's import list has what the glue uses", async () => {
  const require = createRequire(import.meta.url);
  const src = readFileSync(require.resolve('../../../web/node_modules/three/examples/jsm/loaders/EXRLoader.js'), 'utf8');
  const out = await workerSource(async () => src);
  const head = out.slice(0, out.indexOf('export {'));
  assert.match(head, /\bFloatType\b/, 'startWorker(EXRLoader, FloatType) needs FloatType imported by EXRLoader');
  assert.match(out, /import \{ startWorker \} from 'file:.*\/web\/js\/decode-worker\.js';\nstartWorker\(EXRLoader, FloatType\);/);
  assert.match(out, /from 'file:.*\/web\/node_modules\/three\/build\/three\.core\.js'/);
});
