// EXR decoding with three.js's maintained EXRLoader (no hand-written decoder).
// A decoded file becomes a rectangle update for images.js: the data window's
// position and size, and the R, G, B channels as planar Float32Arrays, top row
// first. This module imports nothing, so the page, the decode workers and the
// Node unit tests can each hand it the loader they load their own way.

/**
 * A decode function around three's EXRLoader class: buffer (ArrayBuffer) ->
 * {x, y, width, height, fullWidth, fullHeight, channels: {R, G, B}, names}.
 */
export function makeDecoder(EXRLoader, FloatType) {
  const loader = new EXRLoader().setDataType(FloatType);
  return (buffer) => toUpdate(loader.parse(buffer));
}

function toUpdate({ header, width, height, data }) {
  const names = header.channels.map((c) => c.name);
  if (!['R', 'G', 'B'].every((n) => names.includes(n)) || data.length !== 4 * width * height) {
    throw new Error(`EXR has channels ${names.join(', ')}; the viewer needs R, G and B`);
  }
  const n = width * height;
  const R = new Float32Array(n);
  const G = new Float32Array(n);
  const B = new Float32Array(n);
  // EXRLoader returns RGBA rows bottom-up, the way a WebGL texture wants them.
  for (let row = 0; row < height; row++) {
    for (let x = 0, i = row * width, j = 4 * (height - 1 - row) * width; x < width; x++, i++, j += 4) {
      R[i] = data[j];
      G[i] = data[j + 1];
      B[i] = data[j + 2];
    }
  }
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
 * Import maps do not reach module workers, so a worker cannot import
 * EXRLoader.js as it is: it names 'three' bare and fflate relative to itself.
 * This rewrites the static import specifiers of one module's source to
 * absolute URLs (bare ones through `map`, relative ones against `sourceUrl`),
 * so the source can be imported from a blob: URL. Only statements that start
 * a line (`import ... from '...'`, `export ... from '...'`, `import '...'`)
 * count, which skips examples in comments. A bare specifier without a
 * mapping throws, so a change in three's imports fails loudly.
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
