// Tile feed: turns the event stream's tile announcements into fetched, decoded
// rectangle updates of the job's images, without flooding the service.
//
// - Announcements of one tile coalesce: only the newest is fetched.
// - At most `maxInFlight` fetches run at once, taken round-robin over renders.
// - When a render has more pending tiles than `fullThreshold`, one fetch of
//   the whole merged image replaces them all.
// - Every fetch is stamped when it starts; images.js drops a response for a
//   tile that already holds data from a later fetch.
// Pure logic with injected fetch and decode functions: unit-tested in Node.

export class TileFeed {
  /**
   * @param {object} o
   * @param {import('./images.js').JobImages} o.images
   * @param {(render: string, index: number, signal: AbortSignal) => Promise<ArrayBuffer>} o.fetchTile
   * @param {(render: string, signal: AbortSignal) => Promise<ArrayBuffer>} o.fetchFull
   * @param {(buffer: ArrayBuffer) => Promise<object>} o.decode
   * @param {(render: string) => void} [o.onApplied] called after an update lands
   * @param {(err: Error) => void} [o.onError]
   */
  constructor({ images, fetchTile, fetchFull, decode, onApplied, onError, maxInFlight = 4, fullThreshold }) {
    this.images = images;
    this.fetchTile = fetchTile;
    this.fetchFull = fetchFull;
    this.decode = decode;
    this.onApplied = onApplied ?? (() => {});
    this.onError = onError ?? ((err) => console.error(err));
    this.maxInFlight = maxInFlight;
    this.state = new Map();
    for (const name of images.names()) {
      const img = images.get(name);
      const tiles = img.tilesX * img.tilesY;
      this.state.set(name, {
        pending: new Map(), // tile index -> announcement
        full: false, // a full-image fetch is wanted
        fullInFlight: false,
        threshold: fullThreshold ?? Math.max(8, Math.ceil(tiles / 4)),
      });
    }
    this.inFlight = 0;
    this.clock = 0; // stamps: increases with every fetch started
    this.turn = 0;
    this.closed = false;
    this.controller = new AbortController();
    this.stats = { tileFetches: 0, fullFetches: 0, applied: 0, dropped: 0, errors: 0 };
    this.idleWaiters = [];
  }

  /** A `tile` event: {render, index, ...}. */
  announce(ev) {
    const s = this.state.get(ev.render);
    if (!s || this.closed) return;
    s.pending.set(ev.index, ev);
    if (s.pending.size > s.threshold) s.full = true;
    this.pump();
  }

  /** Fetch the whole image of one render (or of every render). */
  refresh(render) {
    for (const [name, s] of this.state) if (render === undefined || name === render) s.full = true;
    this.pump();
  }

  close() {
    this.closed = true;
    this.controller.abort();
    this.resolveIdle();
  }

  get busy() {
    if (this.inFlight) return true;
    for (const s of this.state.values()) if (s.full || s.pending.size) return true;
    return false;
  }

  /** Resolves when nothing is pending or in flight. */
  idle() {
    if (!this.busy || this.closed) return Promise.resolve();
    return new Promise((resolve) => this.idleWaiters.push(resolve));
  }

  resolveIdle() {
    if (this.busy && !this.closed) return;
    const w = this.idleWaiters;
    this.idleWaiters = [];
    for (const r of w) r();
  }

  nextJob() {
    const names = [...this.state.keys()];
    for (let k = 0; k < names.length; k++) {
      const name = names[(this.turn + k) % names.length];
      const s = this.state.get(name);
      if (s.full && !s.fullInFlight) {
        this.turn += k + 1;
        // Everything announced so far is in the image this fetch will get.
        s.full = false;
        s.pending.clear();
        return { name, full: true };
      }
      if (!s.fullInFlight && s.pending.size) {
        this.turn += k + 1;
        const [index, ev] = s.pending.entries().next().value;
        s.pending.delete(index);
        return { name, index, ev };
      }
    }
    return null;
  }

  pump() {
    while (!this.closed && this.inFlight < this.maxInFlight) {
      const job = this.nextJob();
      if (!job) break;
      this.run(job);
    }
    this.resolveIdle();
  }

  async run(job) {
    const s = this.state.get(job.name);
    const stamp = ++this.clock;
    const signal = this.controller.signal;
    this.inFlight++;
    if (job.full) s.fullInFlight = true;
    try {
      let buffer;
      if (job.full) {
        this.stats.fullFetches++;
        buffer = await this.fetchFull(job.name, signal);
      } else {
        this.stats.tileFetches++;
        buffer = await this.fetchTile(job.name, job.index, signal);
      }
      if (this.closed) return;
      const update = await this.decode(buffer);
      if (this.closed) return;
      update.stamp = stamp;
      if (job.ev && job.ev.samples !== undefined) update.samples = job.ev.samples;
      if (this.images.get(job.name).applyTile(update)) {
        this.stats.applied++;
        this.onApplied(job.name);
      } else {
        this.stats.dropped++;
      }
    } catch (err) {
      if (!this.closed && err?.name !== 'AbortError') {
        this.stats.errors++;
        this.onError(err);
      }
    } finally {
      this.inFlight--;
      if (job.full) s.fullInFlight = false;
      this.pump();
    }
  }
}
