// Decode worker: turns EXR bytes into planar float RGB off the main thread.
// The page sends {init: {three, exrLoader}} with URLs it resolved through its
// import map, then {id, buffer} messages; each answer transfers its arrays.
import { makeDecoder, rewriteImports } from './exr.js';

let decode = null;
let failed = null;

async function init({ three, exrLoader }) {
  const source = await (await fetch(exrLoader)).text();
  const blob = new Blob([rewriteImports(source, exrLoader, { three })], { type: 'text/javascript' });
  const blobUrl = URL.createObjectURL(blob);
  try {
    const [{ EXRLoader }, { FloatType }] = await Promise.all([import(blobUrl), import(three)]);
    decode = makeDecoder(EXRLoader, FloatType);
  } finally {
    URL.revokeObjectURL(blobUrl);
  }
}

let ready = null;
self.onmessage = async ({ data }) => {
  if (data.init) {
    ready = init(data.init).then(
      () => self.postMessage({ ready: true }),
      (err) => {
        failed = String(err?.message ?? err);
        self.postMessage({ ready: false, error: failed });
      },
    );
    return;
  }
  await ready;
  if (!decode) {
    self.postMessage({ id: data.id, error: failed ?? 'decoder not initialised' });
    return;
  }
  try {
    const u = decode(data.buffer);
    const { R, G, B } = u.channels;
    self.postMessage({ id: data.id, update: u }, [R.buffer, G.buffer, B.buffer]);
  } catch (err) {
    self.postMessage({ id: data.id, error: String(err?.message ?? err) });
  }
};
