"""Comparing a service image with the CLI's, with a tolerance that follows from
how each sums its samples.

The CLI adds a pixel's samples one by one into a double; the service adds each
pass's per-sample sum (a double) into the tile's accumulator, so the two double
sums differ by rounding only: relative error below n * 2^-53 (n <= a few
thousand: ~1e-12 at the very worst). The mean is stored as float32, whose ulp
is 2^-24 relative, so a double that differs by 1e-12 relative can round to the
neighbouring float only when it lies that close to a rounding boundary: at most
1 ulp, and most pixels are bit-identical. The sample counts are integers and
must be exactly equal.

The variance of the mean is (sum_sq - sum*mean)/(n-1)/n: the subtraction
cancels, amplifying the relative error by (mean^2 + n var)/(n var), which is
unbounded where the samples of a pixel are (nearly) all equal. So variance is
checked to 1 ulp plus an absolute 1e-12 * (mean^2 + n var) / n: the double
rounding error of sum_sq/n carried through the division by n.
"""
import numpy as np


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in float32 ulps (both finite, same sign or zero)."""
    ia, ib = a.astype(np.float32).view(np.int32).astype(np.int64), b.astype(np.float32).view(np.int32).astype(np.int64)
    ia = np.where(ia < 0, np.int64(-(2**31)) - ia, ia)
    ib = np.where(ib < 0, np.int64(-(2**31)) - ib, ib)
    return np.abs(ia - ib)


def compare(service: dict, cli: dict) -> dict:
    """Assert the service image equals the CLI's within the bounds above; return the figures."""
    assert service["rgb"].shape == cli["rgb"].shape
    assert np.array_equal(service["samples"], cli["samples"]), "sample counts differ"
    colour_ulps = ulps(service["rgb"], cli["rgb"])
    assert colour_ulps.max() <= 1, f"colour differs by {colour_ulps.max()} ulp"
    n = cli["samples"][..., None].astype(np.float64)
    mean2 = cli["rgb"].astype(np.float64) ** 2
    var_a, var_b = service["variance"].astype(np.float64), cli["variance"].astype(np.float64)
    allowed = 1e-12 * (mean2 + n * var_b) / np.maximum(n, 1)
    var_ok = (ulps(service["variance"], cli["variance"]) <= 1) | (np.abs(var_a - var_b) <= allowed)
    assert var_ok.all(), f"{np.count_nonzero(~var_ok)} variance values out of bounds"
    return {"pixels": int(n.size), "colour_bit_identical": float(np.mean(colour_ulps == 0)),
            "variance_bit_identical": float(np.mean(service["variance"] == cli["variance"]))}
