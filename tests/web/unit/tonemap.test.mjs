import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  srgbEncode, srgbByte, toneMapRect, colorScalarRect, falseColorPosition, FALSE_COLOR, luminance,
} from '../../../web/js/tonemap.js';

const close = (a, b, tol, msg) => assert.ok(Math.abs(a - b) <= tol, `${msg ?? ''} ${a} vs ${b} (tol ${tol})`);

test('sRGB curve at known points', () => {
  assert.equal(srgbEncode(0), 0);
  assert.equal(srgbEncode(1), 1);
  assert.equal(srgbEncode(7), 1);
  assert.equal(srgbEncode(-1), 0);
  assert.equal(srgbEncode(NaN), 0);
  close(srgbEncode(0.0031308), 0.04045, 1e-5, 'linear segment meets the power segment');
  close(srgbEncode(0.5), 0.735357, 1e-5);
  close(srgbEncode(0.18), 0.461356, 1e-5);
});

test('exposure is 2^E times the value', () => {
  assert.equal(srgbByte(0.25, 1), srgbByte(0.5, 0));
  assert.equal(srgbByte(1, -2), srgbByte(0.25, 0));
  assert.equal(srgbByte(0.5, 0), 188);
});

test('toneMapRect matches the exact curve within one byte, at every exposure', () => {
  const w = 64, h = 4;
  const rgb = new Float32Array(w * h * 3);
  for (let i = 0; i < rgb.length; i++) rgb[i] = Math.pow(2, -12 + (16 * i) / rgb.length);
  for (const exposure of [-3, -0.5, 0, 1.7, 4]) {
    const out = new Uint8ClampedArray(w * h * 4);
    toneMapRect(rgb, w, out, { x: 0, y: 0, width: w, height: h }, { exposure });
    for (let i = 0; i < w * h; i++) {
      for (let c = 0; c < 3; c++) close(out[4 * i + c], srgbByte(rgb[3 * i + c], exposure), 1, `pixel ${i} E=${exposure}`);
      assert.equal(out[4 * i + 3], 255);
    }
  }
});

test('toneMapRect writes only its rectangle, and NaN and negatives show black', () => {
  const w = 4, h = 3;
  const rgb = new Float32Array(w * h * 3).fill(0.5);
  rgb[3 * 5] = NaN;
  rgb[3 * 5 + 1] = -2;
  rgb[3 * 5 + 2] = Infinity;
  const out = new Uint8ClampedArray(w * h * 4).fill(7);
  toneMapRect(rgb, w, out, { x: 1, y: 1, width: 2, height: 1 });
  assert.deepEqual([...out.slice(0, 4)], [7, 7, 7, 7], 'outside the rectangle is untouched');
  assert.deepEqual([...out.slice(20, 24)], [0, 0, 255, 255], 'NaN, negative, +Inf');
  assert.deepEqual([...out.slice(24, 28)], [188, 188, 188, 255]);
  assert.deepEqual([...out.slice(28, 32)], [7, 7, 7, 7]);
});

test('false colour rises with luminance and with exposure', () => {
  assert.equal(falseColorPosition(0), 0);
  assert.equal(falseColorPosition(Math.pow(2, -10)), 0);
  assert.equal(falseColorPosition(Math.pow(2, 6)), 1);
  close(falseColorPosition(1), 10 / 16, 1e-12);
  const w = 2, rgb = new Float32Array([0.1, 0.1, 0.1, 0.4, 0.4, 0.4]);
  const a = new Uint8ClampedArray(8), b = new Uint8ClampedArray(8);
  toneMapRect(rgb, w, a, { x: 0, y: 0, width: 2, height: 1 }, { tonemap: 'falsecolor' });
  toneMapRect(rgb, w, b, { x: 0, y: 0, width: 2, height: 1 }, { tonemap: 'falsecolor', exposure: 2 });
  // 0.1 at E=2 is 0.4 at E=0: the same colour.
  assert.deepEqual([...b.slice(0, 3)], [...a.slice(4, 7)]);
  close(luminance(1, 1, 1), 1, 1e-12);
});

test('scalar colouring: zero maps to the first colour, max to the last, and max 0 is all zero', () => {
  const v = new Float32Array([0, 0.5, 1, 3]);
  const out = new Uint8ClampedArray(16);
  colorScalarRect(v, 4, out, { x: 0, y: 0, width: 4, height: 1 }, { max: 1 });
  assert.deepEqual([...out.slice(0, 3)], [...FALSE_COLOR.slice(0, 3)]);
  assert.deepEqual([...out.slice(8, 11)], [...FALSE_COLOR.slice(765, 768)]);
  assert.deepEqual([...out.slice(12, 15)], [...FALSE_COLOR.slice(765, 768)], 'clamped');
  const z = new Uint8ClampedArray(16);
  colorScalarRect(new Float32Array(4), 4, z, { x: 0, y: 0, width: 4, height: 1 }, { max: 0 });
  for (let i = 0; i < 4; i++) assert.deepEqual([...z.slice(4 * i, 4 * i + 3)], [...FALSE_COLOR.slice(0, 3)]);
});

test('offset is added after exposure; gamma and filmic follow their curves within one byte', async () => {
  const { displayByte, filmicCurve, srgbEncode: enc } = await import('../../../web/js/tonemap.js');
  const w = 256;
  const rgb = new Float32Array(w * 3);
  for (let i = 0; i < rgb.length; i++) rgb[i] = Math.pow(2, -12 + (20 * i) / rgb.length);
  for (const opts of [
    { exposure: 1, offset: 0.05 }, { exposure: -1, offset: -0.1 }, { tonemap: 'gamma', gamma: 1.6, offset: 0.02 },
    { tonemap: 'gamma', gamma: 4 }, { tonemap: 'filmic', exposure: 2 }, { tonemap: 'filmic', exposure: -3, offset: 0.01 },
  ]) {
    const out = new Uint8ClampedArray(w * 4);
    toneMapRect(rgb, w, out, { x: 0, y: 0, width: w, height: 1 }, opts);
    for (let i = 0; i < w; i++) {
      for (let c = 0; c < 3; c++) close(out[4 * i + c], displayByte(rgb[3 * i + c], opts), 1, `${JSON.stringify(opts)} pixel ${i}`);
    }
  }
  assert.equal(displayByte(0.5, { offset: 0.25 }), Math.round(255 * enc(0.75)));
  assert.equal(displayByte(0.25, { tonemap: 'gamma', gamma: 2 }), Math.round(255 * 0.5));
  close(filmicCurve(1), 0.8038, 1e-3, 'ACES fit at 1');
  assert.equal(filmicCurve(100), 1);
});

test('false colour takes its range; ticks are whole stops inside it', async () => {
  const { log2Ticks } = await import('../../../web/js/tonemap.js');
  assert.equal(falseColorPosition(1, [-2, 2]), 0.5);
  assert.equal(falseColorPosition(4, [-2, 2]), 1);
  const rgb = new Float32Array([1, 1, 1]);
  const a = new Uint8ClampedArray(4);
  toneMapRect(rgb, 1, a, { x: 0, y: 0, width: 1, height: 1 }, { tonemap: 'falsecolor', range: [-2, 2] });
  assert.deepEqual([...a.slice(0, 3)], [...FALSE_COLOR.slice(3 * 128, 3 * 128 + 3)], 'the middle of the table');
  assert.deepEqual(log2Ticks([-10, 6]).map((t) => t.stop), [-10, -8, -6, -4, -2, 0, 2, 4, 6]);
  assert.deepEqual(log2Ticks([-2.5, 1]).map((t) => t.stop), [-2, -1, 0, 1]);
  assert.equal(log2Ticks([-2, 2])[2].at, 0.5);
});

test('the display range: what sRGB shows between black and white, moved by exposure', async () => {
  const { displayRange, srgbByte: byte } = await import('../../../web/js/tonemap.js');
  const [lo, hi] = displayRange({});
  assert.equal(byte(Math.pow(2, hi) * 1.001), 255, 'full white from the top of the range on');
  assert.equal(byte(Math.pow(2, hi) * 0.999), 254);
  assert.equal(byte(Math.pow(2, lo) * 1.001), 1);
  assert.equal(byte(Math.pow(2, lo) * 0.999), 0);
  const [lo2, hi2] = displayRange({ exposure: 3 });
  close(lo2, lo - 3, 1e-9);
  close(hi2, hi - 3, 1e-9);
  assert.deepEqual(displayRange({ tonemap: 'falsecolor', range: [-4, 2], exposure: 1 }), [-5, 1]);
  assert.equal(displayRange({ offset: 0.5 })[0], -Infinity, 'a positive offset shows every value');
});
