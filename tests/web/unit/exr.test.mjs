// Needs SNELL_TEST_EXR: a file tests/web/test_unit_js.py writes with OpenImageIO
// (64x48 at data window (32, 16) of a 128x128 display window; R = x, G = y,
// B = 0.25, and the variance and samples channels the service writes).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { decodeExr } from '../../../web/js/exr-main.js';
import { rewriteImports } from '../../../web/js/exr.js';

const path = process.env.SNELL_TEST_EXR;

test('an EXR tile decodes to its data window, top row first', { skip: !path && 'SNELL_TEST_EXR not set' }, () => {
  const buf = readFileSync(path);
  const u = decodeExr(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength));
  assert.deepEqual([u.x, u.y, u.width, u.height, u.fullWidth, u.fullHeight], [32, 16, 64, 48, 128, 128]);
  assert.ok(u.names.includes('samples') && u.names.includes('variance.R'));
  for (const [i, j] of [[0, 0], [63, 0], [0, 47], [17, 29]]) {
    const k = j * 64 + i;
    assert.equal(u.channels.R[k], 32 + i, `R at ${i},${j}`);
    assert.equal(u.channels.G[k], 16 + j, `G at ${i},${j}`);
    assert.equal(u.channels.B[k], 0.25);
  }
});

test("the worker's import rewrite resolves every import of three's EXRLoader", () => {
  const require = createRequire(import.meta.url);
  const file = require.resolve('../../../web/node_modules/three/examples/jsm/loaders/EXRLoader.js');
  const src = readFileSync(file, 'utf8');
  const base = 'http://h/node_modules/three/examples/jsm/loaders/EXRLoader.js';
  const out = rewriteImports(src, base, { three: 'http://h/node_modules/three/build/three.module.js' });
  assert.match(out, /from 'http:\/\/h\/node_modules\/three\/build\/three\.module\.js'/);
  assert.match(out, /from 'http:\/\/h\/node_modules\/three\/examples\/jsm\/libs\/fflate\.module\.js'/);
  // No static import is left that a blob: URL could not resolve.
  assert.doesNotMatch(out.replace(/^\s*(\/\/|\*).*$/gm, ''), /^(import|export)\b[^;]*?from\s*['"](?!http)/m);
  assert.throws(() => rewriteImports("import x from 'nope';", base, {}), /nope/);
});
