// EXR decoding off the main thread: a small pool of module workers, with the
// main-thread decoder as the fallback when workers cannot start.
const WORKERS = Math.max(1, Math.min(2, (globalThis.navigator?.hardwareConcurrency ?? 2) - 1));

export class DecoderPool {
  constructor(size = WORKERS) {
    this.size = size;
    this.workers = [];
    this.pending = new Map();
    this.nextId = 1;
    this.turn = 0;
    this.mode = 'starting';
    this.started = this.start();
  }

  async start() {
    const init = {
      three: import.meta.resolve('three'),
      exrLoader: import.meta.resolve('three/addons/loaders/EXRLoader.js'),
    };
    try {
      const url = new URL('./decode-worker.js', import.meta.url);
      const ready = [];
      for (let i = 0; i < this.size; i++) {
        const w = new Worker(url, { type: 'module' });
        ready.push(
          new Promise((resolve, reject) => {
            w.onmessage = ({ data }) => (data.ready ? resolve() : reject(new Error(data.error)));
            w.onerror = (e) => reject(new Error(e.message || 'worker failed to load'));
          }),
        );
        w.postMessage({ init });
        this.workers.push(w);
      }
      await Promise.all(ready);
      for (const w of this.workers) {
        w.onmessage = ({ data }) => this.answer(data);
        w.onerror = (e) => console.error('decode worker:', e.message);
      }
      this.mode = 'workers';
    } catch (err) {
      console.warn(`EXR decode workers unavailable (${err.message}); decoding on the main thread`);
      for (const w of this.workers) w.terminate();
      this.workers = [];
      const { decodeExr } = await import('./exr-main.js');
      this.mainDecode = decodeExr;
      this.mode = 'main';
    }
  }

  answer({ id, update, error }) {
    const p = this.pending.get(id);
    if (!p) return;
    this.pending.delete(id);
    if (error) p.reject(new Error(error));
    else p.resolve(update);
  }

  /** Decode EXR bytes; the buffer is transferred to a worker. */
  async decode(buffer) {
    await this.started;
    if (this.mode === 'main') return this.mainDecode(buffer);
    const id = this.nextId++;
    const w = this.workers[this.turn++ % this.workers.length];
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      w.postMessage({ id, buffer }, [buffer]);
    });
  }
}
