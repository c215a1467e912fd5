// The files of an upload and the scene's meshes, matched the way a user
// means them. Files come picked one by one, as a folder (webkitdirectory)
// or in a zip (unpacked here with fflate, never more than MAX_UNPACKED_BYTES).
// Each mesh's `file` is matched to one of them: by its path relative to the
// scene JSON, by path suffix, or by bare name when only one file has it; the
// match is sent under the scene's own name for it, so the service finds it.
import { Unzip, UnzipInflate } from '../node_modules/fflate/esm/browser.js';

/** The coordinator's default upload limit (Settings.max_upload_bytes); it checks its own. */
export const MAX_UNPACKED_BYTES = 256 * 1024 * 1024;

/** A path with `\` as `/`, without `.` segments, `..` applied, no leading `/`. */
export function normalizePath(path) {
  const out = [];
  for (const part of String(path).replace(/\\/g, '/').split('/')) {
    if (part === '' || part === '.') continue;
    if (part === '..') out.pop();
    else out.push(part);
  }
  return out.join('/');
}

const basename = (p) => p.slice(p.lastIndexOf('/') + 1);
const dirname = (p) => (p.includes('/') ? p.slice(0, p.lastIndexOf('/')) : '');

/**
 * Entries of a zip: [{path, blob}], directories and macOS resource forks
 * left out. Throws when the unpacked bytes would pass `limit`.
 */
export function unzipEntries(bytes, limit = MAX_UNPACKED_BYTES) {
  const entries = [];
  let total = 0;
  let failure = null;
  const unzip = new Unzip((file) => {
    if (failure || file.name.endsWith('/') || file.name.startsWith('__MACOSX/')) return;
    const chunks = [];
    file.ondata = (err, chunk, final) => {
      if (failure) return;
      if (err) {
        failure = new Error(`${file.name}: ${err.message}`);
        return;
      }
      total += chunk.length;
      if (total > limit) {
        failure = new Error(`the zip unpacks to more than ${limit} bytes`);
        file.terminate();
        return;
      }
      chunks.push(chunk);
      if (final) entries.push({ path: normalizePath(file.name), blob: new Blob(chunks) });
    };
    file.start();
  });
  unzip.register(UnzipInflate);
  try {
    unzip.push(bytes, true);
  } catch (err) {
    failure ??= new Error(`not a readable zip (${err.message})`);
  }
  if (failure) throw failure;
  if (!entries.length) throw new Error('no files in the zip (is it one?)');
  return entries;
}

/** Every mesh file the scene names: [{field, file}] (field is the error path of the API). */
export function meshFiles(scene) {
  const shapes = scene && typeof scene === 'object' && Array.isArray(scene.shapes) ? scene.shapes : [];
  const out = [];
  shapes.forEach((s, i) => {
    const file = s?.mesh?.file;
    if (typeof file === 'string' && file && !s.mesh.blob) out.push({ field: `scene.shapes[${i}].mesh.file`, file });
  });
  return out;
}

/**
 * Match the scene's mesh files against the pool. pool: [{path, blob,
 * picked}] with paths relative to the folder or zip (a picked file's path is
 * its name); sceneDir: the scene JSON's folder inside that tree ('' when it
 * came on its own). Returns {files: [{name, blob}], errors: [{field,
 * message}]}. Picked files that match no mesh are sent under their own name,
 * so the service can say so; unmatched files of a folder or zip are not sent.
 */
export function matchMeshes(scene, pool, sceneDir = '') {
  const files = new Map(); // name as the scene spells it -> blob
  const errors = [];
  const used = new Set();
  const entries = pool.map((e) => ({ ...e, norm: normalizePath(e.path) }));
  for (const { field, file } of meshFiles(scene)) {
    if (files.has(file)) continue;
    const want = normalizePath(sceneDir ? `${sceneDir}/${file}` : file);
    const rel = normalizePath(file);
    let hits = entries.filter((e) => e.norm === want);
    if (!hits.length) hits = entries.filter((e) => e.norm === rel || e.norm.endsWith(`/${rel}`));
    if (!hits.length) hits = entries.filter((e) => basename(e.norm) === basename(rel));
    if (hits.length > 1) {
      errors.push({ field, message: `${hits.length} uploaded files could be '${file}': ${hits.map((e) => e.path).join(', ')}` });
      continue;
    }
    if (hits.length === 1) {
      files.set(file, hits[0].blob);
      used.add(hits[0]);
    }
  }
  for (const e of entries) {
    if (e.picked && !used.has(e) && !files.has(e.path)) files.set(e.path, e.blob);
  }
  return { files: [...files].map(([name, blob]) => ({ name, blob })), errors };
}

/** The folder of a path inside the pool. */
export const folderOf = dirname;
