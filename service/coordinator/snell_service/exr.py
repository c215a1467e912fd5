"""EXR bytes of merged sums (queue/estimate.py: pixels()), laid out like the CLI's
files (estimate.CHANNELS): R, G, B (the mean), variance.R/G/B (variance of the mean), samples and
error (the pixel's standard error from the replicas), 32-bit float. A tile's EXR has its position in the data
window inside the full image's display window."""
import os
import tempfile

import numpy as np
import OpenImageIO as oiio

from .queue.estimate import CHANNELS


def encode(data: np.ndarray, x: int = 0, y: int = 0, full_width: int | None = None,
           full_height: int | None = None) -> bytes:
    """EXR file content of (h, w, len(CHANNELS)) float32 data placed at (x, y) in the full image."""
    fd, path = tempfile.mkstemp(suffix=".exr")
    os.close(fd)
    try:
        write(data, path, x, y, full_width, full_height)
        with open(path, "rb") as f:
            return f.read()
    finally:
        os.unlink(path)


def error_metadata(rel_error: float | None, band: tuple[float, float] | None, kind: str,
                   replicas: int) -> dict:
    """The error estimate as EXR header attributes, named like the CLI's (renderer/cli/main.cpp)."""
    meta = {"snell:error_kind": kind, "snell:replicas": float(replicas)}
    if rel_error is not None:
        meta["snell:rel_error"] = float(rel_error)
    if band is not None:
        meta["snell:rel_error_low"], meta["snell:rel_error_high"] = float(band[0]), float(band[1])
    return meta


def write(data: np.ndarray, path: str, x: int = 0, y: int = 0, full_width: int | None = None,
          full_height: int | None = None, metadata: dict | None = None) -> None:
    """Write (h, w, len(CHANNELS)) float32 data placed at (x, y) in the full image as an EXR file, with
    `metadata` (name -> float or str) as header attributes."""
    height, width = data.shape[:2]
    spec = oiio.ImageSpec(width, height, len(CHANNELS), oiio.FLOAT)
    spec.channelnames = CHANNELS
    spec.x, spec.y = x, y
    spec.full_x, spec.full_y = 0, 0
    spec.full_width, spec.full_height = full_width or width, full_height or height
    spec.attribute("compression", "zip")
    for name, value in (metadata or {}).items():
        spec.attribute(name, value)
    out = oiio.ImageOutput.create(path)
    if out is None or not out.open(path, spec) or not out.write_image(np.ascontiguousarray(data)):
        raise RuntimeError(f"EXR encoding failed: {oiio.geterror()}")
    out.close()
