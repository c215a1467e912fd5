"""The viewer under load does its work off the main thread and loses nothing.

web/bench.html drives the real modules (tile feed, decode workers, images.js,
draw.js) with two renders receiving 400 tile updates per second, each a real
32x32 EXR, then drags the exposure slider. How responsive that is, is measured
by the benchmark (tests/bench, part `viewer`, against an idle baseline from the
same run); this test checks only what must hold on any machine.
"""
import json

import numpy as np
import pytest

from viewer_browser import artifact, exr_bytes, static_server


@pytest.fixture(scope="module")
def static_web():
    with static_server() as url:
        yield url


def test_two_renders_updating_decode_in_workers_and_apply_every_tile(static_web, browser):
    rng = np.random.default_rng(1)
    tile = exr_bytes(rng.random((32, 32, 3), dtype=np.float32), full=(512, 512))
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    try:
        page.route("**/bench-tile.exr", lambda route: route.fulfill(body=tile, content_type="image/x-exr"))
        page.goto(f"{static_web}/bench.html?size=512&tile=32&rate=400&seconds=2&exr=bench-tile.exr")
        page.wait_for_function("() => document.querySelector('#result').dataset.result !== ''", timeout=60_000)
        result = json.loads(page.locator("#result").get_attribute("data-result"))
        page.screenshot(path=artifact("perf-512.png"))
    finally:
        page.close()
    artifact("perf.json").write_text(json.dumps(result, indent=1))
    assert "error" not in result, result
    assert result["decoder"] == "workers", "EXR decoding should run off the main thread"
    # Every announced tile is either applied or merged into a newer announcement of it; none fail,
    # and every tile announced holds data when the feed is idle (however fast the machine is).
    assert result["errors"] == 0 and result["applied"] > 0, result
    # (a full-image fetch, taken when many tiles are pending, fills the others too).
    assert all(have >= announced for have, announced in zip(result["tiles_with_data"], result["announced_tiles"])), result
    assert result["live"]["frames"] > 0 and result["exposure_drag"]["frames"] > 0, result
    assert result["histograms"] > 0, "the histograms were recomputed as tiles arrived, as the job view does"
    # Two 512^2 renders are PREVIEW_MIN_PIXELS (draw.js): the drag drew previews, and once it
    # stopped the full images replaced them, byte for byte what one full tone map makes.
    assert result["exposure_drag"]["draw_ms"]["previews"] > 0, result["exposure_drag"]
    settled = result["settled"]
    assert not settled["previews_left"] and settled["compared_bytes"] > 0, settled
    assert settled["mismatched_bytes"] == 0, settled
