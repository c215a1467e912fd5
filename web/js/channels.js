// Channels a render's image can show, after tev's channel groups: the RGB
// mean, its luminance, the variance of the mean (the EXR's variance.R/G/B),
// the relative standard deviation sqrt(variance) / |mean| per channel, the
// sample count, and the error: the pixel's standard error from the spread of
// its independent replicas (the estimate a target error stops on, which the
// variance overstates under QMC). Each is laid out as 3 values per pixel (scalars repeated)
// so that one tone map and one histogram serve them all. Pure.
import { luminance } from './tonemap.js';

export const CHANNELS = Object.freeze({
  rgb: { label: 'RGB', needs: null, names: ['R', 'G', 'B'] },
  luminance: { label: 'luminance', needs: null, names: ['Y'] },
  variance: { label: 'variance', needs: 'variance', names: ['var R', 'var G', 'var B'] },
  rsd: { label: 'relative std. dev.', needs: 'variance', names: ['rsd R', 'rsd G', 'rsd B'] },
  samples: { label: 'samples', needs: 'samples', names: ['samples'] },
  error: { label: 'error (replicas)', needs: 'error', names: ['error'] },
});

/** Whether an image (images.js RenderImage) holds what a channel needs. */
export function hasChannel(img, channel) {
  const need = CHANNELS[channel].needs;
  return !need || img[need] !== null;
}

const rsd = (variance, mean) => (mean !== 0 ? Math.sqrt(variance) / Math.abs(mean) : 0);

/** The channel's values of one pixel (1 or 3 numbers), or null outside or when missing. */
export function channelPixel(img, channel, x, y) {
  if (x < 0 || y < 0 || x >= img.width || y >= img.height || !hasChannel(img, channel)) return null;
  const i = y * img.width + x;
  const [r, g, b] = [img.rgb[3 * i], img.rgb[3 * i + 1], img.rgb[3 * i + 2]];
  switch (channel) {
    case 'luminance':
      return [luminance(r, g, b)];
    case 'variance':
      return [img.variance[3 * i], img.variance[3 * i + 1], img.variance[3 * i + 2]];
    case 'rsd':
      return [rsd(img.variance[3 * i], r), rsd(img.variance[3 * i + 1], g), rsd(img.variance[3 * i + 2], b)];
    case 'samples':
      return [img.samples[i]];
    case 'error':
      return [img.error[i]];
    default:
      return [r, g, b];
  }
}

/**
 * Write a rectangle of a channel into out (Float32Array, 3 per pixel of the
 * whole image). 'rgb' needs no copy: use img.rgb itself.
 */
export function channelRect(img, channel, out, rect) {
  const x1 = rect.x + rect.width;
  const y1 = rect.y + rect.height;
  const { rgb, variance: v, samples, error } = img;
  if (!hasChannel(img, channel)) {
    for (let y = rect.y; y < y1; y++) out.fill(0, 3 * (y * img.width + rect.x), 3 * (y * img.width + x1));
    return;
  }
  for (let y = rect.y; y < y1; y++) {
    for (let x = rect.x, i = y * img.width + x; x < x1; x++, i++) {
      const j = 3 * i;
      switch (channel) {
        case 'luminance':
          out[j] = out[j + 1] = out[j + 2] = luminance(rgb[j], rgb[j + 1], rgb[j + 2]);
          break;
        case 'variance':
          out[j] = v[j];
          out[j + 1] = v[j + 1];
          out[j + 2] = v[j + 2];
          break;
        case 'rsd':
          out[j] = rsd(v[j], rgb[j]);
          out[j + 1] = rsd(v[j + 1], rgb[j + 1]);
          out[j + 2] = rsd(v[j + 2], rgb[j + 2]);
          break;
        case 'samples':
          out[j] = out[j + 1] = out[j + 2] = samples[i];
          break;
        case 'error':
          out[j] = out[j + 1] = out[j + 2] = error[i];
          break;
        default:
          out[j] = rgb[j];
          out[j + 1] = rgb[j + 1];
          out[j + 2] = rgb[j + 2];
      }
    }
  }
}
