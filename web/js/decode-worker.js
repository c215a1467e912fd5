// The decode worker's message loop. decode.js starts each worker from a
// blob: module made of three's EXRLoader source (imports rewritten to
// same-origin URLs) followed by a call of startWorker(EXRLoader, FloatType):
// the page's CSP lets a blob: worker run, and its imports are all 'self'.
// Messages: {id, buffer, extras}; each answer transfers its arrays.
import { makeDecoder } from './exr.js';

export function startWorker(EXRLoader, FloatType) {
  const decode = makeDecoder(EXRLoader, FloatType);
  self.onmessage = ({ data }) => {
    try {
      const u = decode(data.buffer, { extras: data.extras });
      const transfer = [u.channels.R.buffer, u.channels.G.buffer, u.channels.B.buffer];
      if (u.extra) transfer.push(...Object.values(u.extra).map((a) => a.buffer));
      self.postMessage({ id: data.id, update: u }, transfer);
    } catch (err) {
      self.postMessage({ id: data.id, error: String(err?.message ?? err) });
    }
  };
  self.postMessage({ ready: true });
}
