"""Debian's Chromium under Playwright (never `playwright install`), and the
small helpers the viewer tests share: artifacts, screenshots as arrays, EXRs."""
import functools
import http.server
import os
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from snell_service.queue.estimate import CHANNELS  # the layout the service writes

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "tests" / "artifacts" / "web"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


# Contract 3d: the header the coordinator serves web/ with.
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
       "connect-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
       "form-action 'self'; frame-ancestors 'none'")


class _StaticHandler(http.server.SimpleHTTPRequestHandler):
    """Static files with the coordinator's CSP, quietly."""

    def end_headers(self):
        self.send_header("Content-Security-Policy", CSP)
        super().end_headers()

    def log_message(self, *args, **kwargs):
        pass


@contextmanager
def static_server(root: Path = ROOT / "web"):
    """web/ over HTTP on a free loopback port, under the viewer's CSP; yields its URL."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_StaticHandler, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@contextmanager
def chromium():
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def artifact(name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS / name


@contextmanager
def _temp_file(suffix: str):
    fd, path = tempfile.mkstemp(suffix=suffix)
    os.close(fd)
    try:
        yield Path(path)
    finally:
        os.unlink(path)


def png_to_array(png: bytes) -> np.ndarray:
    """A PNG screenshot as an (h, w, 3) uint8 array, read with OpenImageIO."""
    with _temp_file(".png") as path:
        path.write_bytes(png)
        px = oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8)
        if px is None or px.size == 0:
            raise RuntimeError(f"cannot read screenshot: {oiio.geterror()}")
        return np.asarray(px)[..., :3].copy()


def exr_bytes(rgb: np.ndarray, x: int = 0, y: int = 0, full: tuple[int, int] | None = None,
              variance: np.ndarray | None = None, samples: np.ndarray | None = None,
              error: np.ndarray | None = None) -> bytes:
    """An EXR laid out as the service writes them (estimate.CHANNELS: R, G, B, variance.*,
    samples, error; zip), its data window at (x, y) of a full image of size `full`."""
    h, w, _ = rgb.shape
    assert CHANNELS == ("R", "G", "B", "variance.R", "variance.G", "variance.B", "samples", "error")
    spec = oiio.ImageSpec(w, h, len(CHANNELS), oiio.FLOAT)
    spec.channelnames = CHANNELS
    spec.x, spec.y = x, y
    spec.full_width, spec.full_height = full or (w, h)
    spec.attribute("compression", "zip")
    pixels = np.zeros((h, w, len(CHANNELS)), np.float32)
    pixels[..., :3] = rgb
    pixels[..., 3:6] = 0 if variance is None else variance
    pixels[..., 6] = 1 if samples is None else samples
    pixels[..., 7] = 0 if error is None else error
    with _temp_file(".exr") as path:
        out = oiio.ImageOutput.create(str(path))
        assert out.open(str(path), spec) and out.write_image(pixels), oiio.geterror()
        out.close()
        return path.read_bytes()


def rgb_exr_bytes(rgb: np.ndarray) -> bytes:
    """A plain RGB EXR (half floats, piz), as a reference rendered elsewhere might be."""
    h, w, _ = rgb.shape
    spec = oiio.ImageSpec(w, h, 3, oiio.HALF)
    spec.channelnames = ("R", "G", "B")
    spec.attribute("compression", "piz")
    with _temp_file(".exr") as path:
        out = oiio.ImageOutput.create(str(path))
        assert out.open(str(path), spec) and out.write_image(rgb.astype(np.float32)), oiio.geterror()
        out.close()
        return path.read_bytes()
