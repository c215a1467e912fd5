"""Tile accumulators and the relative-error estimate from independent replicas.

A tile's accumulator is four arrays: sum and sum_sq (3 float64 per pixel),
samples (1 uint32 per pixel) and replicas (REPLICAS float64 per pixel: the
channel sums r + g + b of each replica's samples), merged from results by plain
addition, in pass order whatever order the results arrive in
(queue/commit.py), so the merged sums of a tile do not depend on which worker
committed what when.

The samples are randomised QMC (Owen-scrambled Sobol), so the per-pixel sample
variance, which assumes independent samples, overstates the error several
times. The renderer deals the samples of each pixel to REPLICAS replicas with
independent scrambles (sample i to replica i mod REPLICAS; renderer/include/
snell/tile_buffer.h), and the estimate is the spread of the replicas' means,
on the per-pixel channel average m with n samples, n_r of them in replica r:
    var_of_mean = sum_r n_r (m_r - m)^2 / ((K - 1) n)     (K replicas with samples)
    relMSE_est  = mean over pixels of var_of_mean / (m^2 + 1e-2)
the renderer's ErrorEstimate, whose comment says why. The 95% interval is over
pixels (independent terms): relMSE_est +- 1.96 sd(terms) / sqrt(pixels), so a
tile's error share is the sum of its pixels' terms and the sum of their squares.
For photon mapping it is the variance only: the bias of the radius is not in it.
"""
import math
from dataclasses import dataclass

import numpy as np
import snell_renderer  # the renderer's module (make build); snell_service.checks says so when it is missing

from ..core.integrators import info

EPS = 1e-2
REPLICAS = snell_renderer.REPLICAS  # kReplicas of renderer/include/snell/tile_buffer.h
Z95 = 1.96
PER_PIXEL = 24 + 24 + 4 + 8 * REPLICAS  # packed bytes: sum, sum_sq, samples, replicas


@dataclass
class Accumulator:
    sum: np.ndarray      # float64, 3 per pixel
    sum_sq: np.ndarray   # float64, 3 per pixel
    samples: np.ndarray  # uint32, 1 per pixel
    replicas: np.ndarray  # float64, REPLICAS per pixel

    @classmethod
    def zeros(cls, pixels: int) -> "Accumulator":
        return cls(np.zeros(3 * pixels), np.zeros(3 * pixels), np.zeros(pixels, np.uint32),
                   np.zeros(REPLICAS * pixels))

    @classmethod
    def from_parts(cls, sum_: bytes, sum_sq: bytes, samples: bytes, replicas: bytes) -> "Accumulator":
        """Views of little-endian bytes as they travel in a TileResult (no copy)."""
        return cls(np.frombuffer(sum_, "<f8"), np.frombuffer(sum_sq, "<f8"), np.frombuffer(samples, "<u4"),
                   np.frombuffer(replicas, "<f8"))

    @classmethod
    def from_bytes(cls, data: bytes | None, pixels: int) -> "Accumulator":
        """The packed form stored in Redis (to_bytes()); zeros when there is none yet."""
        if not data:
            return cls.zeros(pixels)
        n = 24 * pixels
        if len(data) != packed_size(pixels):
            raise ValueError(f"accumulator of {len(data)} bytes for {pixels} pixels")
        view = memoryview(data)  # slices without copies
        c = 2 * n + 4 * pixels
        return cls.from_parts(view[:n], view[n:2 * n], view[2 * n:c], view[c:])

    def to_bytes(self) -> bytes:
        """sum, sum_sq (float64 x 3 per pixel), samples (uint32 per pixel) and replicas
        (float64 x REPLICAS per pixel), little-endian, concatenated."""
        return b"".join((self.sum.astype("<f8", copy=False).tobytes(), self.sum_sq.astype("<f8", copy=False).tobytes(),
                         self.samples.astype("<u4", copy=False).tobytes(),
                         self.replicas.astype("<f8", copy=False).tobytes()))

    def plus(self, other: "Accumulator") -> "Accumulator":
        """A new accumulator: this one's sums with another's added (merging is sample-weighted:
        sums and counts add)."""
        return Accumulator(self.sum + other.sum, self.sum_sq + other.sum_sq, self.samples + other.samples,
                           self.replicas + other.replicas)


def packed_size(pixels: int) -> int:
    return PER_PIXEL * pixels


def mean_and_variance(sum_: np.ndarray, sum_sq: np.ndarray, samples: np.ndarray):
    """Per-channel mean and variance of the mean (0 where fewer than 2 samples), in the
    same operation order as the renderer's image_stats, so equal sums give equal floats."""
    n = np.repeat(samples.astype(np.float64), 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(n > 0, sum_ / n, 0.0)
        var = np.where(n > 1, np.maximum(0.0, (sum_sq - sum_ * mean) / (n - 1)) / n, 0.0)
    return mean, var


def replica_variance(replicas: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: the channel average's mean and the variance of that mean from the
    replicas' spread (0 below 2 samples), the renderer's replica_variance."""
    rs = replicas.reshape(-1, REPLICAS)
    if samples.size and samples[0] >= REPLICAS and (samples == samples[0]).all():
        return _uniform_replica_variance(rs, int(samples[0]))
    return _general_replica_variance(rs, samples)


def _general_replica_variance(rs: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """replica_variance for any samples per pixel (rs: replicas by pixel)."""
    n = samples.astype(np.float64)
    r = np.arange(REPLICAS)
    nr = (samples[:, None] // REPLICAS + (r[None, :] < (samples % REPLICAS)[:, None])).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(n > 0, rs.sum(axis=1) / (3 * n), 0.0)
        d = np.where(nr > 0, rs / (3 * nr) - mean[:, None], 0.0)
        k = np.minimum(samples, REPLICAS).astype(np.float64)
        var = np.where(k > 1, (nr * d * d).sum(axis=1) / ((k - 1) * n), 0.0)
    return mean, var


def _uniform_replica_variance(rs: np.ndarray, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """replica_variance where every pixel has the same samples, at least one per replica
    (a tile's passes give each of its pixels the same samples): the counts are scalars,
    so no per-pixel counts or masks. This runs on every commit. It works a replica's
    column at a time, adding the columns in the order the general form's sums over
    axis 1 do (numpy adds an axis this short in order), so the same floats: numpy's reductions over an axis of length REPLICAS
    were 6x slower than these whole-column operations (266 against 43 us at tile 64,
    where the estimate was the largest Python share of a commit)."""
    n = float(samples)
    nr = (samples // REPLICAS + (np.arange(REPLICAS) < samples % REPLICAS)).astype(np.float64)
    cols = [rs[:, j] for j in range(REPLICAS)]
    total = cols[0].copy()
    for c in cols[1:]:
        total += c
    mean = total / (3 * n)
    spread = None
    for c, count in zip(cols, nr):
        d = c / (3 * count) - mean
        term = count * d * d
        spread = term if spread is None else spread + term
    return mean, spread / ((min(samples, REPLICAS) - 1) * n)


def replica_counts(first: int, count: int) -> np.ndarray:
    """Samples of each replica among sample indices [first, first + count)."""
    r = np.arange(REPLICAS)
    return ((first + count - 1 - r) // REPLICAS - (first - 1 - r) // REPLICAS).astype(np.int64)


def error_sum(acc: Accumulator) -> tuple[float, float] | None:
    """The tile's sums over pixels of the relMSE terms var_of_mean / (mean^2 + eps) and of
    their squares; None if a pixel has < 2 samples."""
    if acc.samples.size == 0 or int(acc.samples.min()) < 2:
        return None
    mean, var = replica_variance(acc.replicas, acc.samples)
    terms = var / (mean * mean + EPS)
    return float(np.sum(terms)), float(np.dot(terms, terms))


def interval(err_sum: float, err_sq: float, pixels: int) -> tuple[float, float, float]:
    """rel_error = sqrt(relMSE estimate) and its 95% interval (low, high) from the sums of
    the pixels' terms and of their squares (central limit theorem over pixels)."""
    est = max(err_sum, 0.0) / pixels
    var = max(0.0, (err_sq - err_sum * est) / (pixels - 1)) if pixels > 1 else 0.0
    half = Z95 * math.sqrt(var / pixels)
    return math.sqrt(est), math.sqrt(max(0.0, est - half)), math.sqrt(est + half)


def rel_mse(image: np.ndarray, reference: np.ndarray) -> float:
    """Measured relMSE of an RGB image against a reference, on the channel average, same eps."""
    a = image.reshape(-1, 3).mean(axis=1).astype(np.float64)
    b = reference.reshape(-1, 3).mean(axis=1).astype(np.float64)
    return float(np.mean((a - b) ** 2 / (b * b + EPS)))


# The channels of pixels() and of every EXR, the CLI's layout (renderer/src/io/image_io.cpp).
CHANNELS = ("R", "G", "B", "variance.R", "variance.G", "variance.B", "samples", "error")


def pixels(acc: Accumulator, width: int, height: int) -> np.ndarray:
    """(height, width, len(CHANNELS)) float32 channels of a rectangle's sums: R, G, B (the
    mean), variance.R/G/B (variance of the mean, independent samples assumed), samples and
    error: the pixel's estimated standard error of the channel average's mean from the
    replicas' spread, sqrt(replica_variance), the renderer's ImageStats::error; the image's
    relMSE estimate (error_sum) is the mean of error^2 / (mean^2 + EPS) over pixels."""
    mean, var = mean_and_variance(acc.sum, acc.sum_sq, acc.samples)
    _, spread = replica_variance(acc.replicas, acc.samples)
    out = np.empty((height, width, len(CHANNELS)), np.float32)
    out[..., 0:3] = mean.reshape(height, width, 3)
    out[..., 3:6] = var.reshape(height, width, 3)
    out[..., 6] = acc.samples.reshape(height, width)
    out[..., 7] = np.sqrt(spread).reshape(height, width)
    return out


def error_kind(integrator: str) -> str:
    return "variance only" if info(integrator).biased else "variance"
