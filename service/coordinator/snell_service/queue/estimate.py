"""Tile accumulators and the relative-error estimate from the variance channels.

A tile's accumulator is three arrays: sum and sum_sq (3 float64 per pixel) and
samples (1 uint64 per pixel), merged from results by plain addition, so the
merge order never changes a sample count and changes a colour only by double
rounding. The estimate follows the usual relMSE with eps = 1e-2:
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
    samples: np.ndarray  # uint64, 1 per pixel

    @classmethod
    def zeros(cls, pixels: int) -> "Accumulator":
        return cls(np.zeros(3 * pixels), np.zeros(3 * pixels), np.zeros(pixels, np.uint64))

    @classmethod
    def from_redis(cls, fields: dict, pixels: int) -> "Accumulator":
        if not fields:
            return cls.zeros(pixels)
        return cls(np.frombuffer(fields[b"sum"], np.float64).copy(),
                   np.frombuffer(fields[b"sum_sq"], np.float64).copy(),
                   np.frombuffer(fields[b"samples"], np.uint64).copy())

    def to_redis(self) -> dict:
        return {"sum": self.sum.tobytes(), "sum_sq": self.sum_sq.tobytes(), "samples": self.samples.tobytes()}

    def add(self, sum_: np.ndarray, sum_sq: np.ndarray, samples: np.ndarray) -> None:
        self.sum += sum_
        self.sum_sq += sum_sq
        self.samples += samples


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
    if acc.samples.size == 0 or int(acc.samples.min()) < 2:
        return None
    mean, var = mean_and_variance(acc.sum, acc.sum_sq, acc.samples)
    m = mean.reshape(-1, 3).mean(axis=1)
    v = var.reshape(-1, 3).mean(axis=1)
    return float(np.sum(v / (m * m + EPS)))


def rel_mse(image: np.ndarray, reference: np.ndarray) -> float:
    """Measured relMSE of an RGB image against a reference, on the channel average, same eps."""
    a = image.reshape(-1, 3).mean(axis=1).astype(np.float64)
    b = reference.reshape(-1, 3).mean(axis=1).astype(np.float64)
    return float(np.mean((a - b) ** 2 / (b * b + EPS)))
