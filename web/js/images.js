// Image data of the renders: one linear float RGB buffer per render (and,
// once an update brings them, the variance of the mean and the sample
// count), updated by rectangles (x, y, width, height, channels), the way tev
// takes updates.
// Each update carries a stamp (when its fetch started); a tile keeps the
// newest stamp applied to it, so a slow, older response never overwrites a
// newer one. Pure: runs in Node for the unit tests.

const MAX_DIRTY_RECTS = 64;

export class RenderImage {
  /**
   * @param {string} name render name
   * @param {number} width image width in pixels
   * @param {number} height image height in pixels
   * @param {number} tileSize the job's tile size (for stamps and tile lookups)
   */
  constructor(name, width, height, tileSize = 32) {
    this.name = name;
    this.width = width;
    this.height = height;
    this.tileSize = tileSize;
    this.tilesX = Math.ceil(width / tileSize);
    this.tilesY = Math.ceil(height / tileSize);
    this.rgb = new Float32Array(width * height * 3);
    this.variance = null; // Float32Array, 3 per pixel, once an update has it
    this.samples = null; // Float32Array, 1 per pixel, once an update has it
    this.error = null; // Float32Array, 1 per pixel (the replicas' standard error), once an update has it
    this.tileStamps = new Float64Array(this.tilesX * this.tilesY).fill(-1);
    this.tileSamples = new Float64Array(this.tilesX * this.tilesY);
    this.hasData = false;
    this.version = 0;
    this.dirty = [];
  }

  tileIndexAt(x, y) {
    return Math.floor(y / this.tileSize) * this.tilesX + Math.floor(x / this.tileSize);
  }

  tileRect(index) {
    const tx = index % this.tilesX;
    const ty = Math.floor(index / this.tilesX);
    const x = tx * this.tileSize;
    const y = ty * this.tileSize;
    return { x, y, width: Math.min(this.tileSize, this.width - x), height: Math.min(this.tileSize, this.height - y) };
  }

  /** Whether a tile has received any data. */
  tileHasData(index) {
    return this.tileStamps[index] >= 0;
  }

  /** Tiles (indices) that a rectangle overlaps. */
  tilesIn(rect) {
    const out = [];
    const tx0 = Math.floor(rect.x / this.tileSize);
    const ty0 = Math.floor(rect.y / this.tileSize);
    const tx1 = Math.floor((rect.x + rect.width - 1) / this.tileSize);
    const ty1 = Math.floor((rect.y + rect.height - 1) / this.tileSize);
    for (let ty = ty0; ty <= ty1; ty++) for (let tx = tx0; tx <= tx1; tx++) out.push(ty * this.tilesX + tx);
    return out;
  }

  /**
   * Apply a rectangle of pixels. update: {x, y, width, height, channels:
   * {R, G, B}} with one Float32Array per channel, row-major, top row first;
   * optional extra: {VR, VG, VB, S, E?} (variance, samples, error, same layout),
   * stamp and samples. Returns false when every tile the update covers
   * already holds newer data (nothing changes).
   */
  applyTile(update) {
    const { x, y, width, height, channels } = update;
    const stamp = update.stamp ?? Infinity;
    // Clip to the image.
    const x0 = Math.max(0, x);
    const y0 = Math.max(0, y);
    const x1 = Math.min(this.width, x + width);
    const y1 = Math.min(this.height, y + height);
    if (x1 <= x0 || y1 <= y0) return false;
    const rect = { x: x0, y: y0, width: x1 - x0, height: y1 - y0 };
    const tiles = this.tilesIn(rect).filter((t) => this.tileStamps[t] <= stamp);
    if (!tiles.length) return false;
    const { R, G, B } = channels;
    const extra = update.extra ?? null;
    if (extra) {
      this.variance ??= new Float32Array(this.width * this.height * 3);
      this.samples ??= new Float32Array(this.width * this.height);
      if (extra.E) this.error ??= new Float32Array(this.width * this.height);
    }
    for (const t of tiles) {
      const tr = this.tileRect(t);
      const cx0 = Math.max(tr.x, x0);
      const cy0 = Math.max(tr.y, y0);
      const cx1 = Math.min(tr.x + tr.width, x1);
      const cy1 = Math.min(tr.y + tr.height, y1);
      for (let py = cy0; py < cy1; py++) {
        let src = (py - y) * width + (cx0 - x);
        let dst = 3 * (py * this.width + cx0);
        for (let px = cx0; px < cx1; px++, src++, dst += 3) {
          this.rgb[dst] = R[src];
          this.rgb[dst + 1] = G[src];
          this.rgb[dst + 2] = B[src];
          if (extra) {
            this.variance[dst] = extra.VR[src];
            this.variance[dst + 1] = extra.VG[src];
            this.variance[dst + 2] = extra.VB[src];
            this.samples[dst / 3] = extra.S[src];
            if (extra.E) this.error[dst / 3] = extra.E[src];
          }
        }
      }
      this.tileStamps[t] = stamp;
      if (update.samples !== undefined) this.tileSamples[t] = update.samples;
      this.markDirty({ x: cx0, y: cy0, width: cx1 - cx0, height: cy1 - cy0 });
    }
    this.hasData = true;
    this.version++;
    return true;
  }

  markDirty(rect) {
    this.dirty.push(rect);
    if (this.dirty.length > MAX_DIRTY_RECTS) this.dirty = [boundingRect(this.dirty)];
  }

  markAllDirty() {
    this.dirty = [{ x: 0, y: 0, width: this.width, height: this.height }];
  }

  /** The dirty rectangles since the last call, and forget them. */
  takeDirty() {
    const d = this.dirty;
    this.dirty = [];
    return d;
  }

  /** Linear RGB at a pixel, or null outside the image. */
  pixel(x, y) {
    if (x < 0 || y < 0 || x >= this.width || y >= this.height) return null;
    const i = 3 * (y * this.width + x);
    return [this.rgb[i], this.rgb[i + 1], this.rgb[i + 2]];
  }
}

export function boundingRect(rects) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const r of rects) {
    x0 = Math.min(x0, r.x);
    y0 = Math.min(y0, r.y);
    x1 = Math.max(x1, r.x + r.width);
    y1 = Math.max(y1, r.y + r.height);
  }
  return { x: x0, y: y0, width: x1 - x0, height: y1 - y0 };
}

/** The images of one job, by render name, and an external reference once one is loaded. */
export class JobImages {
  constructor(job) {
    this.jobId = job.id;
    this.width = job.width;
    this.height = job.height;
    this.tileSize = job.tile_size;
    this.renders = new Map();
    for (const r of job.renders) this.renders.set(r.name, new RenderImage(r.name, job.width, job.height, job.tile_size));
    this.reference = null; // {name, label, image}
  }

  get(name) {
    return this.renders.get(name) ?? (this.reference?.name === name ? this.reference.image : undefined);
  }

  /** The renders' names (the job's order). */
  renderNames() {
    return [...this.renders.keys()];
  }

  /** Every image: the renders, then the reference. */
  names() {
    return this.reference ? [...this.renders.keys(), this.reference.name] : [...this.renders.keys()];
  }

  /**
   * Set the external reference from a decoded EXR update; its display window
   * must be the job's image size. Returns the reference's name.
   */
  setReference(update, label) {
    const w = update.fullWidth ?? update.width;
    const h = update.fullHeight ?? update.height;
    if (w !== this.width || h !== this.height) {
      throw new Error(`the reference is ${w}×${h} pixels; this job's images are ${this.width}×${this.height}`);
    }
    const image = new RenderImage(REFERENCE, this.width, this.height, this.tileSize);
    image.tileStamps.fill(0); // known everywhere, outside its data window as zero
    image.applyTile({ ...update, stamp: 0 });
    this.reference = { name: REFERENCE, label, image };
    return REFERENCE;
  }

  clearReference() {
    this.reference = null;
  }
}

/** The reference's name among the images: no render can have it (render names are [A-Za-z0-9_.-]). */
export const REFERENCE = '@reference';
