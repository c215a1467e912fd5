// Difference metrics of an image against a reference, after tev: error,
// absolute, squared, relative absolute and relative squared error.
// Each is computed per channel and averaged over R, G, B into one value per
// pixel. Relative errors divide by |reference| + RELATIVE_EPSILON so black
// pixels do not blow up. Pure: runs in Node for the unit tests.

export const RELATIVE_EPSILON = 1e-2;

export const METRICS = Object.freeze({
  error: { label: 'Error (A − ref)', signed: true, fn: (a, b) => a - b },
  absolute: { label: 'Absolute error', signed: false, fn: (a, b) => Math.abs(a - b) },
  squared: { label: 'Squared error', signed: false, fn: (a, b) => (a - b) * (a - b) },
  relative: {
    label: 'Relative absolute error',
    signed: false,
    fn: (a, b) => Math.abs(a - b) / (Math.abs(b) + RELATIVE_EPSILON),
  },
  relative_squared: {
    label: 'Relative squared error',
    signed: false,
    fn: (a, b) => ((a - b) * (a - b)) / (b * b + RELATIVE_EPSILON),
  },
});

function finite(v) {
  return Number.isFinite(v) ? v : 0;
}

/**
 * Per-pixel metric of rgb against ref (both interleaved RGB, same size) over a
 * rectangle, written into out (Float32Array, one value per pixel).
 */
export function differenceRect(rgb, ref, width, out, rect, metric = 'relative') {
  const fn = METRICS[metric].fn;
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      const j = 3 * i;
      out[i] =
        (fn(finite(rgb[j]), finite(ref[j])) +
          fn(finite(rgb[j + 1]), finite(ref[j + 1])) +
          fn(finite(rgb[j + 2]), finite(ref[j + 2]))) /
        3;
    }
  }
}

/** Whole-image per-pixel metric map. */
export function differenceMap(rgb, ref, width, height, metric = 'relative') {
  const out = new Float32Array(width * height);
  differenceRect(rgb, ref, width, out, { x: 0, y: 0, width, height }, metric);
  return out;
}

/** Mean over every pixel and channel of the relative absolute error. */
export function meanRelativeError(rgb, ref) {
  const fn = METRICS.relative.fn;
  let sum = 0;
  for (let j = 0; j < rgb.length; j++) sum += fn(finite(rgb[j]), finite(ref[j]));
  return rgb.length ? sum / rgb.length : 0;
}

/**
 * Summary of a metric map: mean, max magnitude and the 99th percentile of the
 * magnitude (the legend's default range, robust against fireflies).
 */
export function summarize(values) {
  const n = values.length;
  if (!n) return { mean: 0, max: 0, p99: 0 };
  let sum = 0;
  let max = 0;
  const mags = new Float32Array(n);
  for (let i = 0; i < n; i++) {
    sum += values[i];
    const m = Math.abs(values[i]);
    mags[i] = m;
    if (m > max) max = m;
  }
  mags.sort();
  const p99 = mags[Math.min(n - 1, Math.floor(0.99 * n))];
  return { mean: sum / n, max, p99 };
}

/** Same eps as the service's estimate (queue/estimate.py), so the two are comparable. */
export const REL_MSE_EPSILON = 1e-2;

/**
 * Measured relMSE of an image against a reference on the per-pixel channel
 * average: mean((a - r)^2 / (r^2 + eps)), the quantity whose square root the
 * service's rel_error estimates from the variance channels.
 */
export function relMse(rgb, ref) {
  const n = rgb.length / 3;
  let sum = 0;
  for (let i = 0; i < n; i++) {
    const a = (finite(rgb[3 * i]) + finite(rgb[3 * i + 1]) + finite(rgb[3 * i + 2])) / 3;
    const b = (finite(ref[3 * i]) + finite(ref[3 * i + 1]) + finite(ref[3 * i + 2])) / 3;
    sum += ((a - b) * (a - b)) / (b * b + REL_MSE_EPSILON);
  }
  return n ? sum / n : 0;
}
