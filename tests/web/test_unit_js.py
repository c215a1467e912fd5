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
    """64x48 pixels at (32, 16) of a 128x128 image: R = x, G = y, B = 0.25."""
    w, h = 64, 48
    rgb = np.zeros((h, w, 3), np.float32)
    rgb[..., 0] = 32 + np.arange(w)[None, :]
    rgb[..., 1] = 16 + np.arange(h)[:, None]
    rgb[..., 2] = 0.25
    return exr_bytes(rgb, 32, 16, (128, 128))


@pytest.fixture(scope="module")
def tile_exr(tmp_path_factory):
    path = tmp_path_factory.mktemp("exr") / "tile.exr"
    path.write_bytes(tile_exr_bytes())
    return path


@pytest.mark.parametrize("name", sorted(p.name for p in UNIT.glob("*.test.mjs")))
def test_viewer_module(name, tile_exr):
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is not installed (deploy/setup.sh installs nodejs)")
    if not (ROOT / "web" / "node_modules" / "three").is_dir():
        pytest.fail("web/node_modules is missing: run deploy/setup.sh (npm ci in web/)")
    run = subprocess.run([node, "--test", "--test-reporter=tap", str(UNIT / name)], cwd=ROOT,
                         env={**os.environ, "SNELL_TEST_EXR": str(tile_exr)},
                         capture_output=True, text=True, timeout=120)
    print(run.stdout[-4000:])
    assert run.returncode == 0, run.stdout[-8000:] + run.stderr[-4000:]
    assert "# fail 0" in run.stdout and "# skipped 0" in run.stdout
