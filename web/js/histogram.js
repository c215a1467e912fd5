// A log-luminance histogram of an image (3 values per pixel, as channels.js
// lays them out), the way tev shows one. The range is whole stops around the
// positive values, at most MAX_STOPS wide; values below it are counted apart,
// and so are values that are zero, negative or not finite. A large image is
// read at a pixel stride, so that one histogram never costs more than
// MAX_PIXELS pixels' work while tiles arrive (the shape is the same). Pure.
import { luminance } from './tonemap.js';

export const HISTOGRAM_BINS = 64;
export const MAX_STOPS = 24;
export const MAX_PIXELS = 1 << 16;

/**
 * {lo, hi, bins, counts, below, nonpositive, total, stride}: counts[k] holds
 * the pixels (every stride-th) whose log2 luminance l has
 * floor((l - lo) / (hi - lo) * bins) = k (the top edge goes into the last bin).
 */
export function logLuminanceHistogram(values, pixels, bins = HISTOGRAM_BINS, maxPixels = MAX_PIXELS) {
  const stride = Math.max(1, Math.ceil(pixels / maxPixels));
  let min = Infinity;
  let max = -Infinity;
  let total = 0;
  for (let i = 0; i < pixels; i += stride) {
    const l = luminance(values[3 * i], values[3 * i + 1], values[3 * i + 2]);
    if (l > 0 && l < Infinity) {
      if (l < min) min = l;
      if (l > max) max = l;
    }
    total++;
  }
  const counts = new Uint32Array(bins);
  if (!(max > 0)) return { lo: 0, hi: 1, bins, counts, below: 0, nonpositive: total, total, stride };
  const hi = Math.ceil(Math.log2(max));
  let lo = Math.floor(Math.log2(min));
  if (hi - lo > MAX_STOPS) lo = hi - MAX_STOPS;
  const span = hi > lo ? hi - lo : 1;
  const scale = bins / span;
  let below = 0;
  let nonpositive = 0;
  for (let i = 0; i < pixels; i += stride) {
    const l = luminance(values[3 * i], values[3 * i + 1], values[3 * i + 2]);
    if (!(l > 0 && l < Infinity)) {
      nonpositive++;
      continue;
    }
    const k = Math.floor((Math.log2(l) - lo) * scale);
    if (k < 0) below++;
    else counts[k < bins ? k : bins - 1]++;
  }
  return { lo, hi: lo + span, bins, counts, below, nonpositive, total, stride };
}
