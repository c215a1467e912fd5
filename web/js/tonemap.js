// Tone mapping: the one place where linear values become display bytes.
//
// A shown value is x = 2^E · v + offset (E is the exposure), then one curve:
// sRGB (IEC 61966-2-1), a plain gamma x^(1/γ), a filmic curve (the ACES fit
// of Narkowicz 2015, then sRGB), or false colour of the luminance of x on a
// log2 range [lo, hi] (viridis). Difference maps use the same false-colour
// table on a linear [0, max] range, or a diverging one for signed error.
// Everything here is pure and runs unchanged in Node for the unit tests.

export const DEFAULT_FALSE_COLOR_RANGE = Object.freeze([-10, 6]);

/** The sRGB transfer curve of a linear value, clamped to [0, 1]. */
export function srgbEncode(linear) {
  if (!(linear > 0)) return 0;
  if (linear >= 1) return 1;
  return linear <= 0.0031308 ? 12.92 * linear : 1.055 * Math.pow(linear, 1 / 2.4) - 0.055;
}

/** The ACES filmic fit (Narkowicz 2015), clamped to [0, 1]. */
export function filmicCurve(x) {
  if (!(x > 0)) return 0;
  const y = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14);
  return y < 1 ? y : 1;
}

/** The display curve of a tone map, [0, inf) -> [0, 1]; false colour has none. */
export function displayCurve(tonemap, gamma = 2.2) {
  if (tonemap === 'gamma') return (x) => (x > 0 ? (x < 1 ? Math.pow(x, 1 / gamma) : 1) : 0);
  if (tonemap === 'filmic') return (x) => srgbEncode(filmicCurve(x));
  return srgbEncode;
}

/** The exact display byte of one channel value. */
export function displayByte(value, { exposure = 0, offset = 0, tonemap = 'srgb', gamma = 2.2 } = {}) {
  return Math.round(255 * displayCurve(tonemap, gamma)(value * Math.pow(2, exposure) + offset));
}

/** The exact sRGB byte at exposure E (offset 0). */
export const srgbByte = (value, exposure = 0) => displayByte(value, { exposure });

// Curves as byte tables over [0, domain]: sampled finely enough that a
// table's byte differs from the exact one by at most one (sRGB is steepest,
// 12.92, near zero; filmic's slope there is 0.03/0.14 before sRGB).
const LUTS = {
  srgb: { size: 1 << 14, domain: 1 },
  filmic: { size: 1 << 16, domain: 16 },
};
const lutCache = new Map();
function curveLut(tonemap) {
  let t = lutCache.get(tonemap);
  if (!t) {
    const { size, domain } = LUTS[tonemap];
    const curve = displayCurve(tonemap);
    const lut = new Uint8ClampedArray(size + 1);
    for (let i = 0; i <= size; i++) lut[i] = Math.round(255 * curve((i / size) * domain));
    t = { lut, size, domain };
    lutCache.set(tonemap, t);
  }
  return t;
}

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

/** Position in [0, 1] of a luminance on the false-colour scale: log2 from lo (0) to hi (1). */
export function falseColorPosition(luminance, [lo, hi] = DEFAULT_FALSE_COLOR_RANGE) {
  if (!(luminance > 0)) return 0;
  return Math.max(0, Math.min(1, (Math.log2(luminance) - lo) / (hi - lo)));
}

/** Rec. 709 luminance of linear RGB. */
export function luminance(r, g, b) {
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

/** Ticks of a log2 range: whole stops, at most `max` of them, as {stop, at} with at in [0, 1]. */
export function log2Ticks([lo, hi], max = 9) {
  const span = hi - lo;
  if (!(span > 0)) return [];
  const step = Math.max(1, Math.ceil(span / (max - 1)));
  const ticks = [];
  for (let s = Math.ceil(lo / step) * step; s <= hi + 1e-9; s += step) ticks.push({ stop: s, at: (s - lo) / span });
  return ticks;
}

// --- rectangles -------------------------------------------------------------------

/**
 * Tone-map a rectangle of an interleaved 3-value float image into RGBA bytes.
 * src: Float32Array (width*height*3); out: Uint8ClampedArray (width*height*4);
 * rect: {x, y, width, height}. opts: {exposure, offset, tonemap: 'srgb' |
 * 'gamma' | 'filmic' | 'falsecolor', gamma, range: [lo, hi] (false colour)}.
 * NaN and negatives show black; everything past the curve's top saturates.
 */
export function toneMapRect(src, width, out, rect, opts = {}) {
  const { exposure = 0, offset = 0, tonemap = 'srgb' } = opts;
  const scale = Math.pow(2, exposure);
  if (tonemap === 'falsecolor') return falseColorRect(src, width, out, rect, scale, offset, opts.range);
  if (tonemap === 'gamma' || !LITTLE_ENDIAN) return exactRect(src, width, out, rect, scale, offset, opts);
  const { lut, size, domain } = curveLut(tonemap === 'filmic' ? 'filmic' : 'srgb');
  const s = (scale * size) / domain;
  const o = (offset * size) / domain;
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  // One 32-bit store per pixel: RGBA bytes in memory order on a little-endian machine.
  const out32 = new Uint32Array(out.buffer, out.byteOffset, out.byteLength >> 2);
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      const r = src[3 * i] * s + o;
      const g = src[3 * i + 1] * s + o;
      const b = src[3 * i + 2] * s + o;
      const br = r > 0 ? lut[r < size ? (r + 0.5) | 0 : size] : 0;
      const bg = g > 0 ? lut[g < size ? (g + 0.5) | 0 : size] : 0;
      const bb = b > 0 ? lut[b < size ? (b + 0.5) | 0 : size] : 0;
      out32[i] = (0xff000000 | (bb << 16) | (bg << 8) | br) >>> 0;
    }
  }
}

function exactRect(src, width, out, rect, scale, offset, { tonemap = 'srgb', gamma = 2.2 }) {
  const curve = displayCurve(tonemap, gamma);
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      for (let c = 0; c < 3; c++) out[4 * i + c] = Math.round(255 * curve(src[3 * i + c] * scale + offset));
      out[4 * i + 3] = 255;
    }
  }
}

function falseColorRect(src, width, out, rect, scale, offset, range = DEFAULT_FALSE_COLOR_RANGE) {
  const [lo, hi] = range;
  const inv = 1 / (hi - lo);
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * width + x; x < x1; x++, i++) {
      const l = scale * luminance(src[3 * i], src[3 * i + 1], src[3 * i + 2]) + offset;
      let t = l > 0 ? (Math.log2(l) - lo) * inv : 0;
      t = t > 0 ? (t < 1 ? t : 1) : 0;
      const k = 3 * Math.round(t * 255);
      out[4 * i] = FALSE_COLOR[k];
      out[4 * i + 1] = FALSE_COLOR[k + 1];
      out[4 * i + 2] = FALSE_COLOR[k + 2];
      out[4 * i + 3] = 255;
    }
  }
}

/**
 * The luminance interval, before exposure and offset, that the display
 * resolves: log2 of the smallest value shown brighter than black and of the
 * smallest shown at full white (for false colour, the ends of its range).
 * -Infinity when every positive value is shown (a positive offset).
 */
export function displayRange(opts = {}) {
  const { exposure = 0, offset = 0, tonemap = 'srgb', gamma = 2.2 } = opts;
  let xlo;
  let xhi;
  if (tonemap === 'falsecolor') {
    const [lo, hi] = opts.range ?? DEFAULT_FALSE_COLOR_RANGE;
    [xlo, xhi] = [Math.pow(2, lo), Math.pow(2, hi)];
  } else {
    const curve = displayCurve(tonemap, gamma);
    xlo = firstAt(curve, 0.5 / 255);
    xhi = firstAt(curve, 254.5 / 255);
  }
  const back = (x) => (x - offset > 0 ? Math.log2((x - offset) / Math.pow(2, exposure)) : -Infinity);
  return [back(xlo), back(xhi)];
}

// The smallest x at which a rising curve reaches level (bisection in log2 x).
function firstAt(curve, level) {
  let lo = -40;
  let hi = 10;
  for (let k = 0; k < 60; k++) {
    const mid = (lo + hi) / 2;
    if (curve(Math.pow(2, mid)) >= level) hi = mid;
    else lo = mid;
  }
  return Math.pow(2, hi);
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

/** CSS linear-gradient stops of a colour table, for the legends. */
export function legendGradient(signed = false, steps = 9) {
  const table = signed ? DIVERGING_COLOR : FALSE_COLOR;
  const stops = [];
  for (let s = 0; s < steps; s++) {
    const k = 3 * Math.round((s / (steps - 1)) * 255);
    stops.push(`rgb(${table[k]}, ${table[k + 1]}, ${table[k + 2]}) ${((100 * s) / (steps - 1)).toFixed(1)}%`);
  }
  return `linear-gradient(to right, ${stops.join(', ')})`;
}
