"""Part `viewer`: the web viewer stays responsive at 1024x1024 with two renders updating.

web/bench.html drives the viewer's real modules (tile feed, decode workers,
images.js, draw.js): two 1024x1024 renders get 400 tile updates a second, each
a real 32x32 EXR decoded in a worker, and both histograms recomputed every
500 ms as the job view does; then the exposure slider is dragged (draw.js
lookChanged: a preview of every second pixel each frame, the full images once
it stops), and dragged again with previews off (a full re-tone-map of both
images every frame). The page runs under the viewer's CSP. Baseline, same run,
same page: rate 0, the browser drawing the same two images with nothing
arriving. Every figure is stated against it; the drag's draw time also against
the drag without previews, same page.
"""
import json
import sys

import numpy as np

from .common import REPO, Env

sys.path.insert(0, str(REPO / "tests" / "web"))
# The browser tests' launcher and CSP static server, not copies.
from viewer_browser import chromium, exr_bytes, static_server  # noqa: E402


def run_page(url: str, size: int, rate: int, seconds: float) -> dict:
    tile = exr_bytes(np.random.default_rng(1).random((32, 32, 3), dtype=np.float32), full=(size, size))
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.route("**/bench-tile.exr", lambda route: route.fulfill(body=tile, content_type="image/x-exr"))
        page.goto(f"{url}/bench.html?size={size}&tile=32&rate={rate}&seconds={seconds}&exr=bench-tile.exr")
        page.wait_for_function("() => document.querySelector('#result').dataset.result !== ''", timeout=120_000)
        return json.loads(page.locator("#result").get_attribute("data-result"))


def responsiveness(env: Env) -> dict:
    size, seconds = (256, 1) if env.smoke else (1024, 5)
    with static_server(REPO / "web") as url:  # served under the viewer's CSP
        idle = run_page(url, size, 0, seconds)
        loaded = run_page(url, size, 400, seconds)
    base = idle["live"]["frame_interval_ms"]
    live = loaded["live"]
    row = {
        "size": size, "tile_updates_per_s": 400, "decoder": loaded["decoder"], "tiles_applied": loaded["applied"],
        "errors": loaded["errors"],
        "idle_frame_ms_p95": base["p95"],
        "live_frame_ms_p95": live["frame_interval_ms"]["p95"],
        "live_frame_p95_vs_idle": live["frame_interval_ms"]["p95"] / base["p95"],
        "live_draw_ms_mean": live["draw_ms"]["mean"],
        "live_draw_vs_idle_frame": live["draw_ms"]["mean"] / base["mean"],
        "drag_frame_ms_p95": loaded["exposure_drag"]["frame_interval_ms"]["p95"],
        "drag_frame_p95_vs_idle": loaded["exposure_drag"]["frame_interval_ms"]["p95"] / base["p95"],
        "drag_draw_ms_mean": loaded["exposure_drag"]["draw_ms"]["mean"],
        "drag_full_frame_ms_p95": loaded["exposure_drag_full"]["frame_interval_ms"]["p95"],
        "drag_full_draw_ms_mean": loaded["exposure_drag_full"]["draw_ms"]["mean"],
        "drag_draw_vs_full": loaded["exposure_drag"]["draw_ms"]["mean"] / loaded["exposure_drag_full"]["draw_ms"]["mean"],
        "decode_ms_mean": loaded["decode_ms_mean"],
        "histogram_ms_mean": loaded["histogram_ms_mean"],
    }
    env.say(f"  {size}^2 x2 renders at 400 tiles/s: frame p95 {row['live_frame_ms_p95']:.1f} ms "
            f"({row['live_frame_p95_vs_idle']:.2f}x idle), draw {row['live_draw_ms_mean']:.2f} ms/frame; "
            f"exposure drag frame p95 {row['drag_frame_ms_p95']:.1f} ms ({row['drag_frame_p95_vs_idle']:.2f}x idle), "
            f"draw {row['drag_draw_vs_full']:.2f}x the drag without previews")
    return {"rows": [row], "idle": idle, "loaded": loaded}
