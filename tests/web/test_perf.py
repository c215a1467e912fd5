"""The viewer stays responsive at 1024x1024 with two renders updating.

web/bench.html drives the real modules (tile feed, decode workers, images.js,
draw.js): two 1024x1024 renders are announced 400 tile updates per second, each
fetched as a real 32x32 EXR and decoded in a worker; then the exposure slider is
dragged (every frame a full re-tone-map of both images). The figures are printed
and saved as tests/artifacts/web/perf.json. The page is served by a plain static
server: this measures the viewer, not the service.

Frame intervals depend on what else the 2 cores run, so the bounds are loose;
the main-thread work per frame (draw_ms) is the figure that says the design
holds: decoding is off the main thread and tiles cost little to composite.
"""
import functools
import http.server
import json
import threading

import numpy as np
import pytest

from viewer_browser import ROOT, artifact, chromium, exr_bytes


@pytest.fixture(scope="module")
def static_web():
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(ROOT / "web"))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def test_two_1024_renders_updating_stay_responsive(static_web):
    rng = np.random.default_rng(1)
    tile = exr_bytes(rng.random((32, 32, 3), dtype=np.float32), full=(1024, 1024))
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.route("**/bench-tile.exr", lambda route: route.fulfill(body=tile, content_type="image/x-exr"))
        page.goto(f"{static_web}/bench.html?size=1024&tile=32&rate=400&seconds=5&exr=bench-tile.exr")
        page.wait_for_function("document.querySelector('#result').dataset.result !== ''", timeout=60_000)
        result = json.loads(page.locator("#result").get_attribute("data-result"))
        page.screenshot(path=artifact("perf-1024.png"))
    artifact("perf.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    assert "error" not in result, result
    assert result["decoder"] == "workers", "EXR decoding should run off the main thread"
    assert result["applied"] >= 500 and result["errors"] == 0, result
    live = result["live"]
    assert live["draw_ms"]["mean"] < 8, live          # compositing and tone-mapping tiles is cheap
    assert live["frame_interval_ms"]["p95"] < 100, live  # frames keep coming while tiles pour in
    drag = result["exposure_drag"]
    assert drag["draw_ms"]["mean"] < 100, drag       # a full re-tone-map of 2 x 1 Mpx, at >= 10 fps
