"""Image error metrics against a reference, per pixel and channel, averaged.

- relMSE = mean((x - r)^2 / (r^2 + eps)), eps = 1e-2 (the usual guard for dark
  pixels, as in Rousselle et al.). The reference's own noise adds its variance
  of the mean to every squared difference; that expected term,
  mean(var_r / (r^2 + eps)), is subtracted ("relmse"), and the raw value is kept
  ("relmse_raw"). References are rendered with 16x or more the largest budget.
- RMSE = sqrt(mean((x - r)^2)).
- SMAPE = mean(2 |x - r| / (|x| + |r| + 1e-2)).
- FLIP (HDR-FLIP, mean over the image) when the flip-evaluator package is installed.
"""
import numpy as np

EPS = 1e-2


def relmse(x: np.ndarray, ref: np.ndarray, ref_variance: np.ndarray | None = None) -> tuple[float, float]:
    """(corrected, raw) relMSE; the correction subtracts the reference's expected noise term."""
    denom = ref * ref + EPS
    raw = float(np.mean((x - ref) ** 2 / denom))
    if ref_variance is None:
        return raw, raw
    return raw - float(np.mean(ref_variance / denom)), raw


def rmse(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((x - ref) ** 2)))


def smape(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.mean(2.0 * np.abs(x - ref) / (np.abs(x) + np.abs(ref) + EPS)))


def flip_available() -> bool:
    try:
        import flip_evaluator  # noqa: F401
        return True
    except ImportError:
        return False


def flip(x: np.ndarray, ref: np.ndarray) -> float | None:
    try:
        import flip_evaluator
    except ImportError:
        return None
    _, mean, _ = flip_evaluator.evaluate(np.ascontiguousarray(ref, np.float32), np.ascontiguousarray(x, np.float32),
                                         "HDR")
    return float(mean)


def all_metrics(x: np.ndarray, ref: dict, with_flip: bool = True) -> dict:
    """Every metric of image x (h, w, 3) against a reference EXR dict (rgb, variance)."""
    rel, raw = relmse(x, ref["rgb"], ref.get("variance"))
    out = {"relmse": rel, "relmse_raw": raw, "rmse": rmse(x, ref["rgb"]), "smape": smape(x, ref["rgb"])}
    out["flip"] = flip(x, ref["rgb"]) if with_flip else None
    return out


def region_agreement(a: dict, b: dict, grid: int = 8) -> dict:
    """Compare two converged images by the means of a grid x grid of regions: the
    largest |difference| in units of the combined standard error, and the mean
    relative difference of the region means (how the PT and PM references are checked)."""
    h, w, _ = a["rgb"].shape
    zs, rels = [], []
    for gy in range(grid):
        for gx in range(grid):
            ys, xs = slice(gy * h // grid, (gy + 1) * h // grid), slice(gx * w // grid, (gx + 1) * w // grid)
            n = a["rgb"][ys, xs].shape[0] * a["rgb"][ys, xs].shape[1]
            ma, mb = a["rgb"][ys, xs].mean(axis=(0, 1)), b["rgb"][ys, xs].mean(axis=(0, 1))
            se = np.sqrt(a["variance"][ys, xs].sum(axis=(0, 1)) / n**2 + b["variance"][ys, xs].sum(axis=(0, 1)) / n**2)
            bright = (ma + mb) * 0.5 > 1e-3
            zs.extend(np.abs(ma - mb)[bright] / np.maximum(se[bright], 1e-12))
            rels.extend((np.abs(ma - mb) / np.maximum((ma + mb) * 0.5, 1e-12))[bright])
    return {"max_z": float(np.max(zs)) if zs else 0.0, "median_z": float(np.median(zs)) if zs else 0.0,
            "mean_rel_diff": float(np.mean(rels)) if rels else 0.0,
            "max_rel_diff": float(np.max(rels)) if rels else 0.0}
