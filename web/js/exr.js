// EXR decoding with three.js's maintained EXRLoader (no hand-written decoder).
// A decoded file becomes a rectangle update for images.js: the data window's
// position and size, the R, G, B channels as planar Float32Arrays, top row
// first, and, when the file has them and they are asked for, the variance,
// sample and per-pixel error channels the service writes. This module imports
// nothing, so the decode workers and the Node unit tests can each hand it the
// loader they load their own way.

// The extra channels, renamed to what EXRLoader decodes: variance and samples
// as R, G, B, A in one pass, the error as Y (a one-channel file) in another.
const VARIANCE_AS_RGBA = Object.freeze({ 'variance.R': 'R', 'variance.G': 'G', 'variance.B': 'B', samples: 'A' });
const ERROR_AS_Y = Object.freeze({ error: 'Y' });

/**
 * A decode function around three's EXRLoader class: (buffer, {extras}) ->
 * {x, y, width, height, fullWidth, fullHeight, channels: {R, G, B}, names,
 * extra?: {VR, VG, VB, S, E?}} (E: the error, when the file has it).
 */
export function makeDecoder(EXRLoader, FloatType) {
  const loader = new EXRLoader().setDataType(FloatType);
  return (buffer, { extras = false } = {}) => {
    // The renamed copies first: parse() may keep views of its input.
    const renamed = extras ? extraChannelsAsRgba(buffer) : null;
    const errorRenamed = extras ? extraChannelsAsRgba(buffer, ERROR_AS_Y) : null;
    const update = toUpdate(loader.parse(buffer));
    if (renamed) {
      const { R, G, B, A } = planes(loader.parse(renamed), true);
      update.extra = { VR: R, VG: G, VB: B, S: A };
      if (errorRenamed) update.extra.E = planes(loader.parse(errorRenamed)).R; // Y is expanded to R, G, B
    }
    return update;
  };
}

function planes({ width, height, data }, alpha = false) {
  const n = width * height;
  const R = new Float32Array(n);
  const G = new Float32Array(n);
  const B = new Float32Array(n);
  const A = alpha ? new Float32Array(n) : null;
  // EXRLoader returns RGBA rows bottom-up, the way a WebGL texture wants them.
  for (let row = 0; row < height; row++) {
    for (let x = 0, i = row * width, j = 4 * (height - 1 - row) * width; x < width; x++, i++, j += 4) {
      R[i] = data[j];
      G[i] = data[j + 1];
      B[i] = data[j + 2];
      if (A) A[i] = data[j + 3];
    }
  }
  return { R, G, B, A };
}

function toUpdate(parsed) {
  const { header, width, height, data } = parsed;
  const names = header.channels.map((c) => c.name);
  if (!['R', 'G', 'B'].every((n) => names.includes(n)) || data.length !== 4 * width * height) {
    throw new Error(`EXR has channels ${names.join(', ')}; the viewer needs R, G and B`);
  }
  const { R, G, B } = planes(parsed);
  const dw = header.dataWindow;
  const disp = header.displayWindow;
  return {
    x: dw.xMin - disp.xMin,
    y: dw.yMin - disp.yMin,
    width,
    height,
    fullWidth: disp.xMax - disp.xMin + 1,
    fullHeight: disp.yMax - disp.yMin + 1,
    channels: { R, G, B },
    names,
  };
}

/**
 * EXRLoader decodes only channels named R, G, B (and A), or Y. To read the
 * extra channels with the same maintained decoder, a copy of the file gets a
 * channel list renamed by `as` (by default variance.R/G/B named R/G/B and
 * samples named A), and the colour channels get names EXRLoader skips. Only
 * the header's `channels` attribute changes (EXRLoader reads the chunks of a
 * single-part file in order, not through the offset table). Returns null when
 * the file is not a single-part file with every channel `as` names.
 */
export function extraChannelsAsRgba(buffer, as = VARIANCE_AS_RGBA) {
  const bytes = new Uint8Array(buffer);
  const view = new DataView(buffer);
  if (bytes.length < 8 || view.getUint32(0, true) !== 20000630) return null;
  if (view.getUint32(4, true) & 0x1800) return null; // deep or multi-part
  let pos = 8;
  const cstring = () => {
    const end = bytes.indexOf(0, pos);
    if (end < 0) throw new Error('EXR header is truncated');
    const s = new TextDecoder().decode(bytes.subarray(pos, end));
    pos = end + 1;
    return s;
  };
  while (pos < bytes.length && bytes[pos] !== 0) {
    const name = cstring();
    const type = cstring();
    const size = view.getInt32(pos, true);
    const valueAt = pos + 4;
    if (size < 0 || valueAt + size > bytes.length) throw new Error('EXR header is truncated');
    if (name === 'channels' && type === 'chlist') {
      const value = renameChannelList(bytes.subarray(valueAt, valueAt + size), as);
      if (!value) return null;
      const out = new Uint8Array(bytes.length - size + value.length);
      out.set(bytes.subarray(0, pos));
      new DataView(out.buffer).setInt32(pos, value.length, true);
      out.set(value, valueAt);
      out.set(bytes.subarray(valueAt + size), valueAt + value.length);
      return out.buffer;
    }
    pos = valueAt + size;
  }
  return null;
}

function renameChannelList(list, as) {
  const enc = new TextEncoder();
  const dec = new TextDecoder();
  const parts = [];
  const seen = new Set();
  let pos = 0;
  while (pos < list.length && list[pos] !== 0) {
    const end = list.indexOf(0, pos);
    if (end < 0 || end + 17 > list.length) return null;
    const name = dec.decode(list.subarray(pos, end));
    // Names EXRLoader does not decode keep their place and their bytes.
    const renamed = as[name] ?? (['R', 'G', 'B', 'A', 'Y', 'RY', 'BY'].includes(name) ? `${name}.skip` : name);
    if (name in as) seen.add(name);
    parts.push(enc.encode(renamed), new Uint8Array([0]), list.subarray(end + 1, end + 17));
    pos = end + 17; // pixel type, pLinear + reserved, x and y sampling
  }
  if (seen.size !== Object.keys(as).length) return null;
  parts.push(new Uint8Array([0]));
  const out = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
  let at = 0;
  for (const p of parts) {
    out.set(p, at);
    at += p.length;
  }
  return out;
}

/**
 * Import maps do not reach module workers (and the viewer's CSP allows none),
 * so a worker cannot import EXRLoader.js as it is: it names 'three' bare and
 * fflate relative to itself. This rewrites the static import specifiers of
 * one module's source to absolute URLs (bare ones through `map`, relative
 * ones against `sourceUrl`), so the source can run as a blob: worker whose
 * imports are all same-origin URLs. Only statements that start a line
 * (`import ... from '...'`, `export ... from '...'`, `import '...'`) count,
 * which skips examples in comments. A bare specifier without a mapping
 * throws, so a change in three's imports fails loudly.
 */
export function rewriteImports(source, sourceUrl, map) {
  const statement = /^((?:import|export)\b[^;'"]*?(?:\bfrom\s*)?|import\s*)(['"])([^'"\n]+)\2/gm;
  return source.replace(statement, (whole, head, q, spec) => {
    let url;
    if (/^(\.{1,2}\/|\/)/.test(spec)) url = new URL(spec, sourceUrl).href;
    else if (/^[a-z][a-z0-9+.-]*:/i.test(spec)) url = spec;
    else if (Object.hasOwn(map, spec)) url = map[spec];
    else throw new Error(`no URL for the bare import '${spec}' in ${sourceUrl}`);
    return `${head}${q}${url}${q}`;
  });
}
