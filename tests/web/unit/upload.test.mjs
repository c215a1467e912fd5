import { test } from 'node:test';
import assert from 'node:assert/strict';
import { zipSync, strToU8 } from '../../../web/node_modules/fflate/esm/browser.js';
import { matchMeshes, unzipEntries, normalizePath, meshFiles } from '../../../web/js/upload.js';

const glass = { shapes: [{ quad: {} }, { mesh: { file: 'meshes/glass_blob.obj' } }, { mesh: { file: 'meshes/glass_blob.obj' } }] };
const blob = (s) => new Blob([s]);

test('paths normalise', () => {
  assert.equal(normalizePath('./a//b/../c\\d.obj'), 'a/c/d.obj');
  assert.equal(normalizePath('/x/y'), 'x/y');
});

test('the mesh files a scene names, with their field paths', () => {
  assert.deepEqual(meshFiles(glass).map((m) => m.field), ['scene.shapes[1].mesh.file', 'scene.shapes[2].mesh.file']);
  assert.deepEqual(meshFiles('not json'), []);
  assert.deepEqual(meshFiles({ shapes: [{ mesh: { file: 'a.obj', blob: 'ab' } }] }), [], 'a blob needs no upload');
});

test('a picked file matches by bare name, sent under the path the scene gives it', () => {
  const { files, errors } = matchMeshes(glass, [{ path: 'glass_blob.obj', blob: blob('m'), picked: true }]);
  assert.deepEqual(errors, []);
  assert.deepEqual(files.map((f) => f.name), ['meshes/glass_blob.obj'], 'once, though two shapes use it');
});

test('in a folder, the path relative to the scene wins over the same name elsewhere', () => {
  const pool = [
    { path: 'scenes/meshes/glass_blob.obj', blob: blob('right'), picked: false },
    { path: 'old/glass_blob.obj', blob: blob('wrong'), picked: false },
    { path: 'scenes/cornell.json', blob: blob('{}'), picked: false },
  ];
  const { files, errors } = matchMeshes(glass, pool, 'scenes');
  assert.deepEqual(errors, []);
  assert.equal(files.length, 1, 'nothing else of the folder is sent');
  assert.equal(files[0].blob, pool[0].blob);
});

test('two files of the same name, neither on the path, are ambiguous; an unmatched picked file is still sent', () => {
  const pool = [
    { path: 'a/glass_blob.obj', blob: blob('1'), picked: false },
    { path: 'b/glass_blob.obj', blob: blob('2'), picked: false },
    { path: 'extra.obj', blob: blob('3'), picked: true },
  ];
  const { files, errors } = matchMeshes(glass, pool);
  assert.equal(errors[0].field, 'scene.shapes[1].mesh.file');
  assert.match(errors[0].message, /a\/glass_blob\.obj, b\/glass_blob\.obj/);
  assert.deepEqual(files.map((f) => f.name), ['extra.obj']);
});

test('a zip unpacks to its files, and one that unpacks past the limit is refused', async () => {
  const zip = zipSync({ 'scene/glass.json': strToU8('{"shapes": []}'), 'scene/meshes/': new Uint8Array(0),
    'scene/meshes/glass_blob.obj': strToU8('v 0 0 0\n'.repeat(1000)) });
  const entries = unzipEntries(zip);
  assert.deepEqual(entries.map((e) => e.path).sort(), ['scene/glass.json', 'scene/meshes/glass_blob.obj']);
  assert.equal(await entries.find((e) => e.path.endsWith('.obj')).blob.text(), 'v 0 0 0\n'.repeat(1000));
  assert.throws(() => unzipEntries(zip, 4000), /more than 4000 bytes/);
  assert.throws(() => unzipEntries(new Uint8Array([80, 75, 3, 4, 1, 2, 3])), /zip/);
});
