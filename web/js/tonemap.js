// Tone mapping: the one place where linear radiance becomes display bytes.
//
// A displayed value is 2^E · v (E is the exposure), then either the sRGB
// transfer curve (clamped to [0, 1]) or a false-colour map of the exposed
// luminance on a log scale. Difference maps use the same false-colour map on
// a linear [0, max] range, or a diverging map for signed error.
// Everything here is pure and runs unchanged in Node for the unit tests.

export const TONEMAPS = Object.freeze(['srgb', 'falsecolor']);

// --- sRGB ---------------------------------------------------------------------

/** The sRGB transfer curve (IEC 61966-2-1) of a linear value in [0, 1]. */
export function srgbEncode(linear) {
  if (!(linear > 0)) return 0;
  if (linear >= 1) return 1;
  return linear <= 0.0031308 ? 12.92 * linear : 1.055 * Math.pow(linear, 1 / 2.4) - 0.055;
}

/** The exact display byte of one linear channel value at exposure E. */
export function srgbByte(value, exposure = 0) {
  return Math.round(255 * srgbEncode(value * Math.pow(2, exposure)));
}

// Linear [0, 1] is sampled finely enough that the table's byte differs from
// srgbByte by at most one (the curve is steepest, 12.92, near zero).
const LUT_SIZE = 1 << 14;
const SRGB_LUT = (() => {
  const lut = new Uint8ClampedArray(LUT_SIZE + 1);
  for (let i = 0; i <= LUT_SIZE; i++) lut[i] = Math.round(255 * srgbEncode(i / LUT_SIZE));
  return lut;
})();

const LITTLE_ENDIAN = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;

// --- false colour ----------------------------------------------------------------

// Viridis, sampled at nine stops (matplotlib's table); linear between stops.
const VIRIDIS = [
  [68, 1, 84], [71, 45, 123], [59, 82, 139], [44, 114, 142], [33, 145, 140],
  [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37],
];
// Blue, white, red for signed values (-1 .. 0 .. 1).
const DIVERGING = [[59, 76, 192], [221, 221, 221], [180, 4, 38]];

function makeTable(stops, size = 256) {
  const table = new Uint8ClampedArray(size * 3);
  for (let i = 0; i < size; i++) {
    const t = (i / (size - 1)) * (stops.length - 1);
    const k = Math.min(Math.floor(t), stops.length - 2);
    const f = t - k;
    for (let c = 0; c < 3; c++) table[3 * i + c] = Math.round(stops[k][c] * (1 - f) + stops[k + 1][c] * f);
  }
  return table;
}
export const FALSE_COLOR = makeTable(VIRIDIS);
export const DIVERGING_COLOR = makeTable(DIVERGING);

/** RGB bytes of the false-colour map at t in [0, 1]. */
export function falseColor(t, table = FALSE_COLOR) {
  const i = Math.max(0, Math.min(255, Math.round((Number.isFinite(t) ? t : 0) * 255)));
  return [table[3 * i], table[3 * i + 1], table[3 * i + 2]];
}

/**
 * Position in [0, 1] of an exposed luminance on the false-colour scale:
 * log2 from 2^-10 (0) to 2^+6 (1), so 1.0 sits at 10/16.
 */
export const FALSE_COLOR_LOG2_RANGE = Object.freeze([-10, 6]);
export function falseColorPosition(luminance) {
  const [lo, hi] = FALSE_COLOR_LOG2_RANGE;
  if (!(luminance > 0)) return 0;
  return Math.max(0, Math.min(1, (Math.log2(luminance) - lo) / (hi - lo)));
}

/** Rec. 709 luminance of linear RGB. */
export function luminance(r, g, b) {
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

// --- rectangles -------------------------------------------------------------------

/**
 * Tone-map a rectangle of an interleaved linear RGB float image into RGBA bytes.
 * rgb: Float32Array (width*height*3); out: Uint8ClampedArray of the same image
 * size (width*height*4); rect: {x, y, width, height} in pixels.
 * opts: {exposure, tonemap: 'srgb'|'falsecolor'}.
 */
export function toneMapRect(rgb, width, out, rect, { exposure = 0, tonemap = 'srgb' } = {}) {
  const scale = Math.pow(2, exposure);
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  if (tonemap === 'falsecolor') {
    for (let y = rect.y; y < y1; y++) {
      for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
        const l = scale * luminance(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]);
        const k = 3 * Math.round(falseColorPosition(l) * 255);
        out[4 * i] = FALSE_COLOR[k];
        out[4 * i + 1] = FALSE_COLOR[k + 1];
        out[4 * i + 2] = FALSE_COLOR[k + 2];
        out[4 * i + 3] = 255;
      }
    }
    return;
  }
  const s = scale * LUT_SIZE;
  const lut = SRGB_LUT;
  if (!LITTLE_ENDIAN) {
    for (let y = rect.y; y < y1; y++) {
      for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
        for (let c = 0; c < 3; c++) {
          const v = rgb[3 * i + c] * s;
          out[4 * i + c] = v > 0 ? lut[v < LUT_SIZE ? (v + 0.5) | 0 : LUT_SIZE] : 0;
        }
        out[4 * i + 3] = 255;
      }
    }
    return;
  }
  // One 32-bit store per pixel: RGBA bytes in memory order on a little-endian machine.
  const out32 = new Uint32Array(out.buffer, out.byteOffset, out.byteLength >> 2);
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      // NaN and negatives show black, everything past 1 saturates.
      const r = rgb[3 * i] * s;
      const g = rgb[3 * i + 1] * s;
      const b = rgb[3 * i + 2] * s;
      const br = r > 0 ? lut[r < LUT_SIZE ? (r + 0.5) | 0 : LUT_SIZE] : 0;
      const bg = g > 0 ? lut[g < LUT_SIZE ? (g + 0.5) | 0 : LUT_SIZE] : 0;
      const bb = b > 0 ? lut[b < LUT_SIZE ? (b + 0.5) | 0 : LUT_SIZE] : 0;
      out32[i] = (0xff000000 | (bb << 16) | (bg << 8) | br) >>> 0;
    }
  }
}

/**
 * Colour a rectangle of a scalar map (difference values) into RGBA bytes:
 * linear from 0 to max for magnitudes, or -max..max on the diverging map when
 * signed is true. A max of 0 (two equal images) colours everything as zero.
 */
export function colorScalarRect(values, width, out, rect, { max = 1, signed = false } = {}) {
  const table = signed ? DIVERGING_COLOR : FALSE_COLOR;
  const inv = max > 0 ? 1 / max : 0;
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      let t = values[i] * inv;
      t = signed ? 0.5 + 0.5 * t : t;
      t = t > 0 ? (t < 1 ? t : 1) : 0; // NaN too goes to 0
      const k = 3 * Math.round(t * 255);
      out[4 * i] = table[k];
      out[4 * i + 1] = table[k + 1];
      out[4 * i + 2] = table[k + 2];
      out[4 * i + 3] = 255;
    }
  }
}

/** CSS linear-gradient stops of a colour table, for the legend. */
export function legendGradient(signed = false, steps = 9) {
  const table = signed ? DIVERGING_COLOR : FALSE_COLOR;
  const stops = [];
  for (let s = 0; s < steps; s++) {
    const k = 3 * Math.round((s / (steps - 1)) * 255);
    stops.push(`rgb(${table[k]}, ${table[k + 1]}, ${table[k + 2]}) ${((100 * s) / (steps - 1)).toFixed(1)}%`);
  }
  return `linear-gradient(to right, ${stops.join(', ')})`;
}
