// A render's progress between the API's status snapshots. Status events come
// only when a pass completes, so the tile events in between are counted
// here: the tiles done in the current pass, and the mean samples per pixel
// over the image (each tile's count is the one its last event gave). A
// snapshot from the API never goes backwards, and nothing counted here
// passes what the service has committed. Pure: unit-tested in Node.

export class RenderProgress {
  /**
   * @param {object} job JobPublic (width, height, tile_size, tiles_x, tiles_y)
   * @param {object} render its RenderPublic
   */
  constructor(job, render) {
    this.tilesX = job.tiles_x ?? Math.ceil(job.width / job.tile_size);
    this.tilesY = job.tiles_y ?? Math.ceil(job.height / job.tile_size);
    this.area = new Float64Array(this.tilesX * this.tilesY);
    for (let t = 0; t < this.area.length; t++) {
      const x = (t % this.tilesX) * job.tile_size;
      const y = Math.floor(t / this.tilesX) * job.tile_size;
      this.area[t] = Math.min(job.tile_size, job.width - x) * Math.min(job.tile_size, job.height - y);
    }
    this.pixels = job.width * job.height;
    this.tileSamples = new Float64Array(this.area.length);
    this.done = new Map(); // pass -> Set of tile indices seen done in it
    this.render = { ...render };
  }

  /** A status snapshot (RenderPublic) from the API. */
  status(render) {
    this.render = { ...render };
    for (const p of [...this.done.keys()]) if (p < render.passes_done) this.done.delete(p);
  }

  /** A `tile` event: {index, pass, samples}. */
  tile(ev) {
    if (!(ev.index >= 0 && ev.index < this.area.length)) return;
    if (ev.pass >= this.render.passes_done) {
      let set = this.done.get(ev.pass);
      if (!set) this.done.set(ev.pass, (set = new Set()));
      set.add(ev.index);
    }
    if (ev.samples > this.tileSamples[ev.index]) this.tileSamples[ev.index] = ev.samples;
  }

  /** What the progress table shows: {passes_done, tiles_done_current_pass, samples}. */
  get view() {
    const r = this.render;
    const tiles = r.tiles_per_pass || this.area.length;
    let passes = r.passes_done ?? 0;
    const cap = r.passes_total ?? Infinity;
    // Passes the tile events show complete, before their status event came.
    while (passes < cap && (this.done.get(passes)?.size ?? 0) >= tiles) passes++;
    const seen = passes === r.passes_done ? Math.max(r.tiles_done_current_pass ?? 0, this.done.get(passes)?.size ?? 0)
      : this.done.get(passes)?.size ?? 0;
    let sum = 0;
    const floor = r.samples ?? 0;
    for (let t = 0; t < this.area.length; t++) sum += this.area[t] * Math.max(floor, this.tileSamples[t]);
    return {
      passes_done: passes,
      tiles_done_current_pass: passes >= cap ? 0 : Math.min(tiles, seen),
      samples: this.pixels ? sum / this.pixels : floor,
    };
  }
}
