"""The main views at a fixed size, compared with stored screenshots.

The job is a test card: coloured emitters and nothing else, so both
integrators see only emission and every pixel but the edges between quads is
exact, whatever the renderer's sampling (the edges carry the pixel filter's
noise). Views: side by side, split, difference and false colour, in a
1400x1000 viewport. Tolerance: a mean difference of at most 1.5 levels and at
most 2% of pixels off by more than 24 levels (edge noise, font hinting).

Regenerate the stored images after an intended change of the viewer's look:
    SNELL_UPDATE_SCREENSHOTS=1 .venv/bin/python -m pytest tests/web/test_screenshots.py
then look at tests/web/screenshots/*.png before committing them.
"""
import os
from pathlib import Path

import numpy as np
import pytest

from viewer_browser import artifact, png_to_array
from viewer_page import JOB_TIMEOUT_S, next_frames, open_viewer, set_layout, wait_synced

STORED = Path(__file__).parent / "screenshots"
UPDATE = os.environ.get("SNELL_UPDATE_SCREENSHOTS") == "1"
MEAN_TOLERANCE = 1.5
OFF_LEVELS, OFF_FRACTION = 24, 0.02


def quad(x0, y0, w, h, radiance):
    return {"quad": {"corner": [x0, y0, 0], "edge_u": [w, 0, 0], "edge_v": [0, h, 0]},
            "emission": {"radiance": radiance, "two_sided": True}}


TEST_CARD = {
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_deg": 40, "width": 64, "height": 48},
    "shapes": [
        quad(-3, 0, 3, 3, [0.8, 0.2, 0.1]), quad(0, 0, 3, 3, [0.1, 0.6, 0.2]),
        quad(-3, -3, 3, 3, [0.1, 0.2, 0.9]), quad(0, -3, 3, 3, [4.0, 4.0, 4.0]),
    ],
}


@pytest.fixture(scope="module")
def test_card(cluster):
    r = cluster.submit({"scene": TEST_CARD, "name": "test card", "tile_size": 16, "renders": [
        {"name": "pt", "integrator": "pt", "spp": 16}, {"name": "pm", "integrator": "pm", "passes": 4}]})
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], JOB_TIMEOUT_S)
    assert job["status"] == "done", job
    return job


VIEWS = {
    "side": {"layout": "side"},
    "split": {"layout": "split"},
    "diff": {"layout": "diff", "also": "#legend"},
    "falsecolor": {"layout": "side", "tonemap": "falsecolor", "also": "#falsecolor-legend"},
    "values": {"layout": "single", "keys": ["0", "+", "+", "+", "+", "+"]},  # 32x: values inside pixels
}


@pytest.mark.parametrize("view", list(VIEWS))
def test_main_view_matches_its_stored_screenshot(view, test_card, cluster, page):
    open_viewer(page, cluster, test_card["id"])
    wait_synced(page, test_card["id"])
    spec = VIEWS[view]
    set_layout(page, spec["layout"])
    if "tonemap" in spec:
        page.select_option("#tonemap", spec["tonemap"])
    page.mouse.move(0, 0)  # no hovered pixel outlined
    for key in spec.get("keys", []):
        page.locator("body").press(key)
    next_frames(page)
    page.wait_for_timeout(300)  # the difference view colours its map once its statistics are in
    next_frames(page)
    for name, selector in ((view, "#panels"), (f"{view}-legend", spec.get("also"))):
        if selector:
            compare(page.locator(selector).screenshot(animations="disabled"), name)


def compare(png: bytes, name: str) -> None:
    artifact(f"screenshot-{name}.png").write_bytes(png)
    stored = STORED / f"{name}.png"
    if UPDATE:
        stored.write_bytes(png)
        return
    assert stored.exists(), f"{stored} is missing: regenerate with SNELL_UPDATE_SCREENSHOTS=1"
    got, want = png_to_array(png).astype(np.int32), png_to_array(stored.read_bytes()).astype(np.int32)
    assert got.shape == want.shape, (name, got.shape, want.shape)
    diff = np.abs(got - want)
    off = float(np.mean(diff.max(axis=-1) > OFF_LEVELS))
    assert diff.mean() <= MEAN_TOLERANCE and off <= OFF_FRACTION, (name, diff.mean(), off)
