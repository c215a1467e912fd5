"""The viewer's pure modules (tone mapping, metrics, tile compositing, the tile
feed, EXR decoding, error parsing) under Node's own test runner."""
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from viewer_browser import exr_bytes

ROOT = Path(__file__).resolve().parents[2]
UNIT = Path(__file__).parent / "unit"


def tile_exr_bytes() -> bytes:
    """64x48 pixels at (32, 16) of a 128x128 image: R = x, G = y, B = 0.25,
    variance (x/1000, y/1000, 0.5), samples x + y and error (x - y) / 64."""
    w, h = 64, 48
    xs, ys = 32 + np.arange(w)[None, :] + 0 * np.arange(h)[:, None], 16 + np.arange(h)[:, None] + 0 * np.arange(w)[None, :]
    rgb = np.stack([xs, ys, np.full((h, w), 0.25)], axis=-1).astype(np.float32)
    variance = np.stack([xs / 1000, ys / 1000, np.full((h, w), 0.5)], axis=-1).astype(np.float32)
    return exr_bytes(rgb, 32, 16, (128, 128), variance=variance, samples=(xs + ys).astype(np.float32),
                     error=((xs - ys) / 64).astype(np.float32))


@pytest.fixture(scope="module")
def tile_exr(tmp_path_factory):
    path = tmp_path_factory.mktemp("exr") / "tile.exr"
    path.write_bytes(tile_exr_bytes())
    return path


def test_viewer_modules(tile_exr):
    """Every tests/web/unit/*.test.mjs in one Node process (each file runs in its own
    child, so one file's state never leaks into another's)."""
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is not installed (deploy/setup.sh installs nodejs)")
    if not (ROOT / "web" / "node_modules" / "three").is_dir():
        pytest.fail("web/node_modules is missing: run deploy/setup.sh (npm ci in web/)")
    files = sorted(str(p) for p in UNIT.glob("*.test.mjs"))
    assert len(files) >= 10, files
    run = subprocess.run([node, "--test", "--test-reporter=tap", *files], cwd=ROOT,
                         env={**os.environ, "SNELL_TEST_EXR": str(tile_exr)},
                         capture_output=True, text=True, timeout=300)
    failed = [line for line in run.stdout.splitlines() if line.lstrip().startswith("not ok")]
    print(run.stdout[-4000:])
    assert run.returncode == 0 and not failed, "\n".join(failed) + run.stdout[-8000:] + run.stderr[-4000:]
    assert "# fail 0" in run.stdout and "# skipped 0" in run.stdout
