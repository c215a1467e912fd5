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
