"""Tile accumulators and the relative-error estimate from the variance channels.

A tile's accumulator is three arrays: sum and sum_sq (3 float64 per pixel) and
samples (1 uint32 per pixel), merged from results by plain addition, in pass
order whatever order the results arrive in (queue/commit.py), so the merged
sums of a tile do not depend on which worker committed what when. The estimate follows the usual relMSE with eps = 1e-2:
    relMSE_est = mean over pixels of var_of_mean / (mean^2 + 1e-2)
on the per-pixel channel average, where var_of_mean = (sum_sq/n - mean^2)/(n - 1)
(computed as max(0, (sum_sq - sum * mean)/(n - 1))/n, like the renderer).
The channel average's variance is taken as the average of the channels'
variances (exact when the channels are fully correlated, as they mostly are).
"""
from dataclasses import dataclass

import numpy as np

EPS = 1e-2


@dataclass
class Accumulator:
    sum: np.ndarray      # float64, 3 per pixel
    sum_sq: np.ndarray   # float64, 3 per pixel
    samples: np.ndarray  # uint32, 1 per pixel

    @classmethod
    def zeros(cls, pixels: int) -> "Accumulator":
        return cls(np.zeros(3 * pixels), np.zeros(3 * pixels), np.zeros(pixels, np.uint32))

    @classmethod
    def from_parts(cls, sum_: bytes, sum_sq: bytes, samples: bytes) -> "Accumulator":
        """Views of little-endian bytes as they travel in a TileResult (no copy)."""
        return cls(np.frombuffer(sum_, "<f8"), np.frombuffer(sum_sq, "<f8"), np.frombuffer(samples, "<u4"))

    @classmethod
    def from_bytes(cls, data: bytes | None, pixels: int) -> "Accumulator":
        """The packed form stored in Redis (to_bytes()); zeros when there is none yet."""
        if not data:
            return cls.zeros(pixels)
        n = 24 * pixels
        if len(data) != packed_size(pixels):
            raise ValueError(f"accumulator of {len(data)} bytes for {pixels} pixels")
        view = memoryview(data)  # slices without copies
        return cls.from_parts(view[:n], view[n:2 * n], view[2 * n:])

    def to_bytes(self) -> bytes:
        """sum, sum_sq (float64 x 3 per pixel) and samples (uint32 per pixel), little-endian, concatenated."""
        return b"".join((self.sum.astype("<f8", copy=False).tobytes(), self.sum_sq.astype("<f8", copy=False).tobytes(),
                         self.samples.astype("<u4", copy=False).tobytes()))

    def plus(self, other: "Accumulator") -> "Accumulator":
        """A new accumulator: this one's sums with another's added (merging is sample-weighted:
        sums and counts add)."""
        return Accumulator(self.sum + other.sum, self.sum_sq + other.sum_sq, self.samples + other.samples)


def packed_size(pixels: int) -> int:
    return 52 * pixels


def mean_and_variance(sum_: np.ndarray, sum_sq: np.ndarray, samples: np.ndarray):
    """Per-channel mean and variance of the mean (0 where fewer than 2 samples), in the
    same operation order as the renderer's image_stats, so equal sums give equal floats."""
    n = np.repeat(samples.astype(np.float64), 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(n > 0, sum_ / n, 0.0)
        var = np.where(n > 1, np.maximum(0.0, (sum_sq - sum_ * mean) / (n - 1)) / n, 0.0)
    return mean, var


def error_sum(acc: Accumulator) -> float | None:
    """The tile's sum over pixels of var_of_mean / (mean^2 + eps); None if a pixel has < 2 samples."""
    if acc.samples.size == 0:
        return None
    lo, hi = int(acc.samples.min()), int(acc.samples.max())
    if lo < 2:
        return None
    if lo == hi:  # every pixel of a tile has the same count: a scalar n, fewer and in-place operations
        n = float(lo)
        mean = acc.sum / n
        var = acc.sum_sq - acc.sum * mean
        np.maximum(var, 0.0, out=var)
        var /= (n - 1) * n
    else:
        mean, var = mean_and_variance(acc.sum, acc.sum_sq, acc.samples)
    # channel sums m3 = 3 m and v3 = 3 v: v / (m^2 + eps) = 3 v3 / (m3^2 + 9 eps)
    m3 = mean[0::3] + mean[1::3] + mean[2::3]  # strided adds: far cheaper than a reduction over a short axis
    v3 = var[0::3] + var[1::3] + var[2::3]
    return 3.0 * float(np.sum(v3 / (m3 * m3 + 9 * EPS)))


def rel_mse(image: np.ndarray, reference: np.ndarray) -> float:
    """Measured relMSE of an RGB image against a reference, on the channel average, same eps."""
    a = image.reshape(-1, 3).mean(axis=1).astype(np.float64)
    b = reference.reshape(-1, 3).mean(axis=1).astype(np.float64)
    return float(np.mean((a - b) ** 2 / (b * b + EPS)))


def pixels(acc: Accumulator, width: int, height: int) -> np.ndarray:
    """(height, width, 7) float32 channels of a rectangle's sums: R, G, B (the mean),
    variance.R/G/B (variance of the mean) and samples, the CLI's EXR layout."""
    mean, var = mean_and_variance(acc.sum, acc.sum_sq, acc.samples)
    out = np.empty((height, width, 7), np.float32)
    out[..., 0:3] = mean.reshape(height, width, 3)
    out[..., 3:6] = var.reshape(height, width, 3)
    out[..., 6] = acc.samples.reshape(height, width)
    return out
