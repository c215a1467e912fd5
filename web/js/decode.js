// EXR decoding off the main thread: a small pool of module workers. Each is
// a blob: module (the CSP's worker-src allows blob:) holding three's
// EXRLoader with its imports resolved to same-origin URLs, so nothing needs
// an import map or eval.
import { rewriteImports } from './exr.js';

const WORKERS = Math.max(1, Math.min(2, (globalThis.navigator?.hardwareConcurrency ?? 2) - 1));
const THREE = new URL('../node_modules/three/build/three.core.js', import.meta.url).href;
const EXR_LOADER = new URL('../node_modules/three/examples/jsm/loaders/EXRLoader.js', import.meta.url).href;
const WORKER_LOOP = new URL('./decode-worker.js', import.meta.url).href;

/** The worker module's source: EXRLoader, then the call that starts the loop. */
export async function workerSource(fetchText = async (url) => (await fetch(url)).text()) {
  const loader = rewriteImports(await fetchText(EXR_LOADER), EXR_LOADER, { three: THREE });
  return `${loader}\nimport { startWorker } from '${WORKER_LOOP}';\nstartWorker(EXRLoader, FloatType);\n`;
}

export class DecoderPool {
  constructor(size = WORKERS) {
    this.size = size;
    this.workers = [];
    this.pending = new Map();
    this.nextId = 1;
    this.turn = 0;
    this.mode = 'starting';
    this.error = null;
    this.started = this.start();
  }

  async start() {
    let url = null;
    try {
      url = URL.createObjectURL(new Blob([await workerSource()], { type: 'text/javascript' }));
      const ready = [];
      for (let i = 0; i < this.size; i++) {
        const w = new Worker(url, { type: 'module' });
        ready.push(new Promise((resolve, reject) => {
          w.onmessage = ({ data }) => (data.ready ? resolve() : reject(new Error(data.error)));
          w.onerror = (e) => reject(new Error(e.message || 'the EXR decode worker failed to load'));
        }));
        this.workers.push(w);
      }
      await Promise.all(ready);
      for (const w of this.workers) {
        w.onmessage = ({ data }) => this.answer(data);
        w.onerror = (e) => console.error('decode worker:', e.message);
      }
      this.mode = 'workers';
    } catch (err) {
      for (const w of this.workers) w.terminate();
      this.workers = [];
      this.mode = 'failed';
      this.error = err;
    } finally {
      if (url) URL.revokeObjectURL(url);
    }
  }

  answer({ id, update, error }) {
    const p = this.pending.get(id);
    if (!p) return;
    this.pending.delete(id);
    if (error) p.reject(new Error(error));
    else p.resolve(update);
  }

  /** Decode EXR bytes (the buffer is transferred to a worker); extras: the variance and samples too. */
  async decode(buffer, { extras = false } = {}) {
    await this.started;
    if (this.mode !== 'workers') throw new Error(`EXR decoding is unavailable: ${this.error?.message ?? this.mode}`);
    const id = this.nextId++;
    const w = this.workers[this.turn++ % this.workers.length];
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      w.postMessage({ id, buffer, extras }, [buffer]);
    });
  }
}
