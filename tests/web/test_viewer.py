"""The viewer in Debian's Chromium against the real service: a redis-server, a
coordinator serving web/ and two snell-worker processes (tests/cluster.py).

The Cornell box is submitted once through the form (the `cornell_run` fixture
watches it while it renders); the tests after it look at that job. Images are
small (80x80, 64x48) so the module runs in well under two minutes on 2 cores.
Screenshots go to tests/artifacts/web/.
"""
import contextlib
import json
import math
import signal
import time

import httpx
import numpy as np
import pytest

from cluster import SCENES, cli_render, exr_from_bytes, wait_until
from viewer_browser import artifact
from viewer_page import (JOB_TIMEOUT_S, applied_tiles, fill_render_row, hover, hover_centre, lit_fraction,
                         next_frames, open_viewer, readout, set_layout, shot, shown_matches, srgb_byte,
                         submit_form, wait_synced)

RES = 80              # Cornell box, pixels a side
TILE = 16             # 25 tiles per pass
PT_SPP = 32           # passes of 1, 2, 4, 8, 16 and 1 spp
PM_PASSES = 48        # of PM_PHOTONS photons each: the job lasts seconds, not one (CI's took ~2 s at 16)
PM_PHOTONS = 20000
REFERENCE_SPP = 32    # the external reference: the CLI's own render of the same scene


def api_exr(cluster, job_id: str, render: str) -> np.ndarray:
    return cluster.exr(job_id, render)["rgb"]


# --- the Cornell box, submitted through the form and watched while it renders --------

@pytest.fixture(scope="module")
def cornell_reference(tmp_path_factory):
    """An EXR of the same Cornell box from the CLI: the external reference."""
    d = tmp_path_factory.mktemp("reference")
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=RES, height=RES)
    (d / "cornell.json").write_text(json.dumps(scene))
    exr = cli_render(d / "cornell.json", d / "cornell-reference.exr", "pt", REFERENCE_SPP, seed=7, threads=1)
    return {"path": d / "cornell-reference.exr", "rgb": exr["rgb"]}


@pytest.fixture(scope="module")
def cornell_run(cluster, browser, cornell_reference):
    """Submit Cornell with PT and PM through the form and load the external
    reference; while the job runs, screenshot the canvas twice and sample the
    progress table beside the API's own numbers; then once more when it is done."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    try:
        open_viewer(page, cluster)
        page.select_option("#scene-source", "cornell")
        page.fill("#width", str(RES))
        page.fill("#height", str(RES))
        page.fill("#tile-size", str(TILE))
        fill_render_row(page, 0, budget="spp", value=PT_SPP)
        fill_render_row(page, 1, budget="passes", value=PM_PASSES, params={"photons_per_pass": PM_PHOTONS})
        answer = submit_form(page)
        assert answer["status"] == 201, answer
        job_id = answer["body"]["id"]
        page.wait_for_function("id => document.querySelector('#job-title').title === id", arg=job_id)
        page.set_input_files("#reference-file", str(cornell_reference["path"]))
        page.wait_for_function("() => document.querySelector('#reference-info').dataset.name !== ''")

        # Two screenshots while the job runs, some tiles apart, and the progress
        # table sampled all along, each sample beside the API's numbers read after it.
        samples = []

        def sample():
            rows = page.locator("#progress").evaluate(
                "(t, id) => t.dataset.jobId === id ? [...t.tBodies[0].rows].map(r => ({...r.dataset})) : []", job_id)
            api = {r["name"]: r for r in cluster.job(job_id)["renders"]}
            samples.extend({"page": row, "api": api[row["render"]]} for row in rows)

        wait_until(lambda: (sample(), applied_tiles(page) >= 4)[1], 60, "the first tiles in the viewer")
        with workers_paused(cluster):
            first_applied = applied_tiles(page)
            first = shot(page, "#panels", "cornell-running-1.png")
            status_at_first = cluster.job(job_id)["status"]
        final_in_page = "['done', 'failed', 'cancelled'].includes(document.querySelector('#job-view').dataset.status)"
        wait_until(lambda: (sample(), applied_tiles(page) >= first_applied + 12 or page.evaluate(final_in_page))[1],
                   60, "more tiles in the viewer")
        # Tiles of a later pass refine pixels already shown, by a little: on a slow
        # machine the second screenshot is taken again until the canvas has moved
        # (or the job has ended, which the test then reports).
        second, status_at_second = None, None

        def moved() -> bool:
            nonlocal second, status_at_second
            with workers_paused(cluster):
                sample()
                second = shot(page, "#panels", "cornell-running-2.png")
                status_at_second = cluster.job(job_id)["status"]
            return changed_fraction(first, second) > 0.01 or status_at_second not in ("queued", "running")
        wait_until(moved, 60, "the canvas to change while the job runs", interval=0.5)
        wait_until(lambda: (sample(), cluster.job(job_id)["status"] != "running" and
                            cluster.job(job_id)["status"] != "queued")[1], JOB_TIMEOUT_S, "the job to end")

        final = cluster.wait_job(job_id, JOB_TIMEOUT_S)
        wait_synced(page, job_id)
        # The chart redraws on its next frame: wait until its last measured points are
        # the error the reference panel shows for the final images.
        page.wait_for_function("""() => {
            const err = JSON.parse(document.querySelector('#reference-info').dataset.relError || '{}');
            const series = JSON.parse(document.querySelector('#chart').dataset.series || '[]');
            const names = Object.keys(err);
            return names.length === 2 && names.every(n => series.some(
                s => s.render === n && s.kind === 'measured' && Math.abs(s.last - err[n]) <= 1e-6 * err[n]));
        }""", timeout=30_000)
        done = shot(page, "#panels", "cornell-done.png")
        chart = json.loads(page.locator("#chart").get_attribute("data-series"))
        info = page.locator("#reference-info")
        measured = {"mse": json.loads(info.get_attribute("data-rel-mse")),
                    "error": json.loads(info.get_attribute("data-rel-error"))}
        page.screenshot(path=artifact("cornell-page.png"), full_page=True)
        yield {"job_id": job_id, "first": first, "second": second, "done": done, "status_at_first": status_at_first,
               "status_at_second": status_at_second,
               "final": final, "progress": samples, "chart": chart, "measured": measured}
    finally:
        context.close()


@contextlib.contextmanager
def workers_paused(cluster):
    """The workers stopped (SIGSTOP) while the page is shot and the API read, so that both
    show one state of the job however fast this machine renders; for well under the
    lease timeout, so no lease is lost."""
    for w in cluster.workers:
        w.proc.popen.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        for w in cluster.workers:
            w.proc.popen.send_signal(signal.SIGCONT)


def changed_fraction(a, b) -> float:
    """The share of pixels of two screenshots more than 8 levels apart in some channel."""
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 8))


def test_form_submission_shows_tiles_before_the_job_is_done(cornell_run):
    assert cornell_run["status_at_first"] in ("queued", "running"), "the job ended before the first screenshot"
    assert cornell_run["status_at_second"] in ("queued", "running"), "the job ended before the second screenshot"
    first, second = cornell_run["first"], cornell_run["second"]
    changed = changed_fraction(first, second)
    assert changed > 0.01, f"the canvas did not change between the two screenshots ({changed:.4f} of pixels)"
    assert lit_fraction(second) > 0.10, "the canvas is blank during the render"
    assert cornell_run["final"]["status"] == "done", cornell_run["final"]


def test_this_pass_and_samples_move_between_pass_ends_and_never_pass_the_api(cornell_run):
    """#14: "this pass" stayed at 0 or 1 tiles, and samples moved only at pass ends."""
    mid_pass, fractional = [], []
    for s in cornell_run["progress"]:
        page, api = s["page"], s["api"]
        done, per_pass = int(page["tilesDone"]), int(page["tilesPerPass"])
        # The API was read after the page: the page never shows more than it.
        assert int(page["passesDone"]) <= api["passes_done"], s
        if int(page["passesDone"]) == api["passes_done"]:
            assert done <= api["tiles_done_current_pass"], s
        if 1 < done < per_pass:
            mid_pass.append(done)
        if float(page["samples"]) != int(float(page["samples"])):
            fractional.append(float(page["samples"]))
    assert mid_pass, f"no sample saw a pass part done: {cornell_run['progress'][-5:]}"
    assert fractional, "the samples column moved only at pass ends"


def test_the_chart_plots_the_error_measured_against_the_reference_beside_the_estimate(cornell_run, cornell_reference,
                                                                                       cluster):
    job_id = cornell_run["job_id"]
    by = {(s["render"], s["kind"]): s for s in cornell_run["chart"]}
    for render in ("pt", "pm"):
        est, meas = by[(render, "estimate")], by[(render, "measured")]
        assert est["points"] >= 3 and meas["points"] >= 2, (est, meas)
        assert meas["last_x"] > meas["first_x"], "measured points over time"
        # The last measured point is the final image against the reference (numpy, the service's
        # formula: relMSE on the channel average, eps 1e-2), plotted as sqrt(relMSE), the unit of
        # the estimate (rel_error).
        a = api_exr(cluster, job_id, render).astype(np.float64).mean(axis=-1)
        b = cornell_reference["rgb"].astype(np.float64).mean(axis=-1)
        want = float(np.mean((a - b) ** 2 / (b * b + 1e-2)))
        assert math.isclose(cornell_run["measured"]["mse"][render], want, rel_tol=1e-5), (render, want)
        assert math.isclose(cornell_run["measured"]["error"][render], math.sqrt(want), rel_tol=1e-5)
        assert math.isclose(meas["last"], math.sqrt(want), rel_tol=1e-5)
    pt = by[("pt", "measured")]
    assert pt["last"] < pt["first"], f"the measured error of pt did not fall ({pt})"


def test_done_job_shows_both_renders_side_by_side_and_the_readout_matches_the_exr(cornell_run, cluster, page,
                                                                                   tmp_path):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)
    panels = page.locator('#panels .panel[data-kind="image"]')
    assert panels.count() == 2
    assert [panels.nth(i).get_attribute("data-render") for i in range(2)] == ["pt", "pm"]
    boxes = [panels.nth(i).bounding_box() for i in range(2)]
    assert boxes[0]["x"] + boxes[0]["width"] <= boxes[1]["x"], "the panels are side by side"
    assert abs(boxes[0]["y"] - boxes[1]["y"]) < 1
    for i, name in enumerate(("pt", "pm")):
        img = shot(page, f'#panels .panel[data-render="{name}"]', f"cornell-done-{name}.png")
        assert lit_fraction(img) > 0.25, f"{name} panel is blank"

    exrs = {name: api_exr(cluster, job_id, name) for name in ("pt", "pm")}
    for name in ("pt", "pm"):
        x, y = hover_centre(page, f'#panels .panel[data-render="{name}"]')
        assert abs(x - RES // 2) <= 1 and abs(y - RES // 2) <= 1, (x, y)
        for render in ("pt", "pm"):
            row = readout(page, render)
            want = exrs[render][y, x]
            got = [row["r"], row["g"], row["b"]]
            assert all(shown_matches(t, float(v)) for t, v in zip(got, want)), (render, x, y, got, want.tolist())
    page.screenshot(path=artifact("cornell-readout.png"), full_page=True)

    # Each render's download is the EXR the API serves (fetched with the token, saved from a blob).
    for name in ("pt", "pm"):
        with page.expect_download() as download:
            page.click(f'#downloads button[data-render="{name}"]')
        assert download.value.suggested_filename == f"{job_id}-{name}.exr"
        data = (tmp_path / f"{name}.exr")
        download.value.save_as(data)
        assert np.array_equal(exr_from_bytes(data.read_bytes(), tmp_path)["rgb"], exrs[name])


def test_pan_and_zoom_are_shared_and_the_split_overlays_two_renders(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)

    def pixel_at(render: str, fx: float, fy: float) -> tuple[int, int]:
        box = page.locator(f'#panels .panel[data-render="{render}"]').bounding_box()
        page.mouse.move(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        next_frames(page)
        r = page.locator("#readout")
        return int(r.get_attribute("data-x")), int(r.get_attribute("data-y"))

    before = pixel_at("pt", 0.3, 0.35)
    page.mouse.wheel(0, -500)  # zoom in at the cursor, over the pt panel
    next_frames(page)
    box = page.locator('#panels .panel[data-render="pt"]').bounding_box()
    page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
    page.mouse.down()
    page.mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.55 * box["height"], steps=4)  # pan
    page.mouse.up()
    next_frames(page)
    after_pt = pixel_at("pt", 0.3, 0.35)
    after_pm = pixel_at("pm", 0.3, 0.35)
    assert after_pt != before, "zoom and pan did not change the view"
    assert after_pt == after_pm, "the panels do not share pan and zoom"
    shot(page, "#panels", "cornell-zoomed.png")

    page.dblclick('#panels .panel[data-render="pt"] canvas')  # fit again
    set_layout(page, "split", a="pt", b="pm")
    assert page.locator("#panels .panel").count() == 1
    shots = {}
    for split in ("0", "0.5", "1"):
        page.fill("#split", split)
        next_frames(page)
        shots[split] = shot(page, '#panels .panel[data-kind="split"]', f"cornell-split-{split}.png")
    w = shots["0.5"].shape[1]
    left, right = slice(0, w // 2 - 2), slice(w // 2 + 2, w)
    # Left of the line is A (all-A at split 1), right of it is B (all-B at split 0),
    # up to a unit of compositing rounding.
    assert np.abs(shots["0.5"][:, left] - shots["1"][:, left]).max() <= 2
    assert np.abs(shots["0.5"][:, right] - shots["0"][:, right]).max() <= 2
    assert np.mean(np.abs(shots["0"] - shots["1"]).max(axis=-1) > 8) > 0.05, "A and B look the same"


def test_exposure_slider_changes_the_displayed_pixels_in_the_expected_direction(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)
    rgb = api_exr(cluster, job_id, "pt")
    x, y = hover_centre(page, '#panels .panel[data-render="pt"]')
    means = {}
    for exposure in (0, 2, -2):
        page.fill("#exposure", str(exposure))
        page.wait_for_function("e => document.querySelector('#exposure-value').textContent === e",
                               arg=f"{exposure:.1f}")
        next_frames(page)
        shown = [int(v) for v in readout(page, "pt")["display"].split(",")]
        want = [srgb_byte(float(v) * 2.0 ** exposure) for v in rgb[y, x]]
        assert all(abs(s - w) <= 1 for s, w in zip(shown, want)), (exposure, shown, want)
        img = shot(page, '#panels .panel[data-render="pt"]', f"cornell-exposure{exposure:+d}.png")
        means[exposure] = float(img.mean())
    assert means[2] > means[0] + 5 > means[-2] + 10, means


def test_difference_of_two_renders_is_the_one_numpy_computes_and_of_one_render_zero(cornell_run, cluster, page):
    """PT against PM (two different images): the viewer's mean relative error, its
    max and the difference under the cursor equal numpy's from the API's EXRs, by
    metrics.js's formula |a - b| / (|b| + 0.01) averaged over R, G, B. Then a render
    against itself shows zero, in the colour of zero. Shown to fail: with
    metrics.js's `relative` metric returning 0 (which the self-difference alone
    let through), the PT/PM mean was 0 against numpy's 0.103."""
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)
    set_layout(page, "diff", a="pt", ref="pm")
    page.wait_for_function("() => { const d = document.querySelector('#diff-stats').dataset;"
                           " return d.a === 'pt' && d.ref === 'pm'; }")
    stats = page.locator("#diff-stats").evaluate("e => ({...e.dataset})")
    a = api_exr(cluster, job_id, "pt").astype(np.float64)
    b = api_exr(cluster, job_id, "pm").astype(np.float64)
    rel = np.abs(a - b) / (np.abs(b) + 1e-2)
    per_pixel = rel.mean(axis=-1)
    assert rel.mean() > 0.01  # two estimates of one image, with their noise: not equal
    assert math.isclose(float(stats["meanRelativeError"]), rel.mean(), rel_tol=1e-4), (stats, rel.mean())
    assert math.isclose(float(stats["max"]), per_pixel.max(), rel_tol=1e-4), (stats, per_pixel.max())
    x, y = hover_centre(page, '#panels .panel[data-kind="diff"]')
    shown = float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value"))
    assert math.isclose(shown, per_pixel[y, x], rel_tol=1e-4, abs_tol=1e-6), (shown, per_pixel[y, x])

    set_layout(page, "diff", a="pm", ref="pm")
    page.wait_for_function("() => { const d = document.querySelector('#diff-stats').dataset;"
                           " return d.a === 'pm' && d.ref === 'pm'; }")
    stats = page.locator("#diff-stats").evaluate("e => ({...e.dataset})")
    assert float(stats["meanRelativeError"]) == 0 and float(stats["max"]) == 0, stats
    hover_centre(page, '#panels .panel[data-kind="diff"]')
    assert float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value")) == 0
    img = shot(page, '#panels .panel[data-kind="diff"]', "cornell-diff-self.png")
    # The image is one colour, the colour of zero (viridis' first, 68 1 84).
    zero = np.all(np.abs(img - np.array([68, 1, 84])) <= 2, axis=-1)
    rows, cols = np.nonzero(zero)
    image = zero[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    assert image.size > 0.4 * zero.size and image.mean() > 0.999, (image.size / zero.size, image.mean())


def test_convergence_chart_has_a_falling_curve_per_render(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)
    page.wait_for_function("() => JSON.parse(document.querySelector('#chart').dataset.series)"
                           ".every(s => s.points >= 3)", timeout=10_000)
    series = json.loads(page.locator("#chart").get_attribute("data-series"))
    assert [s["render"] for s in series] == ["pt", "pm"]
    for s in series:
        history = httpx.get(f"{cluster.url}/api/v1/jobs/{job_id}/renders/{s['render']}/history",
                            headers=cluster.headers()).json()["points"]
        usable = [p for p in history if p["rel_error"] and p["elapsed_s"] > 0]
        assert s["points"] == len(usable), (s, len(usable))
        assert s["last"] < s["first"], f"{s['render']}: the error did not fall ({s})"
        assert s["last_x"] > s["first_x"]
    # uPlot drew it: one legend entry per render beside the x series.
    assert page.locator("#chart .u-legend .u-series").count() == 3
    # #14: the y axis showed only "1" and "0.1". Now it spans the data, with at least 4 ticks inside it.
    page.wait_for_function("() => JSON.parse(document.querySelector('#chart').dataset.yTicks ?? '[]').length > 0")
    ticks = json.loads(page.locator("#chart").get_attribute("data-y-ticks"))
    lo = min(min(s["first"], s["last"]) for s in series)
    hi = max(max(s["first"], s["last"]) for s in series)
    assert len(ticks) >= 4, ticks
    assert all(lo / 2 <= t <= hi * 2 for t in ticks), (ticks, lo, hi)
    # Against samples per pixel instead of time.
    page.select_option("#chart-x", "samples")
    page.wait_for_function("() => document.querySelector('#chart').dataset.x === 'samples'")
    by_samples = {s["render"]: s for s in json.loads(page.locator("#chart").get_attribute("data-series"))}
    assert by_samples["pt"]["last_x"] == PT_SPP, by_samples
    shot(page, "#chart", "cornell-convergence.png")


def test_a_new_layout_fits_the_image_to_its_panels(cornell_run, cluster, page):
    """#14: the three-panel difference view kept the old zoom, and cropped the image."""
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)

    def fitted() -> bool:
        v = page.evaluate("window.snell.view()")
        p = v["panels"][0]
        return math.isclose(v["zoom"], min(p["width"] / RES, p["height"] / RES), rel_tol=1e-9)

    page.locator('#panels .panel[data-render="pt"] canvas').hover()
    page.mouse.wheel(0, -400)
    next_frames(page)
    assert not fitted()
    for layout in ("diff", "side", "single", "split"):
        set_layout(page, layout)
        next_frames(page)
        assert fitted(), (layout, page.evaluate("window.snell.view()"))
        zoom = page.locator("#zoom")
        assert float(zoom.get_attribute("data-zoom")) == page.evaluate("window.snell.view().cssZoom")


# --- underwater: PT against PT without the eta^2 scaling -----------------------------

ETA2 = 1.33 ** 2  # underwater.json: water of ior 1.33 under air of 1


def assert_eta_squared_apart(a: np.ndarray, b: np.ndarray) -> None:
    """a = 1.33^2 b in every value, to float32 rounding of both (a few 1e-7)."""
    ratio = a / b
    assert np.allclose(ratio, ETA2, rtol=1e-5, atol=0), (ratio.min(), ratio.max())


def test_difference_of_pt_against_pt_without_eta_scaling_is_large_under_water(cluster, page):
    open_viewer(page, cluster)
    page.select_option("#scene-source", "underwater")
    page.fill("#width", "64")
    page.fill("#height", "48")
    page.fill("#tile-size", str(TILE))
    page.locator(".render-row").nth(1).locator(".r-remove").click()  # drop PM
    page.click('[data-add="pt_no_eta"]')
    assert page.locator(".render-row").nth(1).locator(".r-name").input_value() == "pt_no_eta"
    assert page.locator('.render-row >> nth=1 >> [data-param="eta_scaling"]').input_value() == "false"
    fill_render_row(page, 0, budget="spp", value=16)
    fill_render_row(page, 1, budget="spp", value=16)
    with page.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as resp:
        page.click("#submit")
    assert resp.value.status == 201, resp.value.text()
    job = resp.value.json()
    assert job["renders"][1]["params"]["eta_scaling"] is False
    cluster.wait_job(job["id"], JOB_TIMEOUT_S)
    wait_synced(page, job["id"])
    set_layout(page, "diff", a="pt", ref="pt_no_eta")
    page.wait_for_function("() => document.querySelector('#diff-stats').dataset.ref === 'pt_no_eta'")
    stats = page.locator("#diff-stats").evaluate("e => ({...e.dataset})")

    a = api_exr(cluster, job["id"], "pt").astype(np.float64)
    b = api_exr(cluster, job["id"], "pt_no_eta").astype(np.float64)
    rel = np.abs(a - b) / (np.abs(b) + 1e-2)
    assert math.isclose(float(stats["meanRelativeError"]), rel.mean(), rel_tol=1e-4), (stats, rel.mean())
    # Every lit pixel under water was lit through the surface, once: with the same
    # seed both renders trace the same paths (a pixel's random numbers depend only on
    # seed, pixel and sample, and roulette uses the eta-free throughput), so each
    # pixel differs by exactly 1.33^2 in every channel, to float rounding.
    lit = b.mean(axis=-1) > 0.02
    assert lit.mean() > 0.5, "the underwater image is mostly black"
    assert_eta_squared_apart(a[lit], b[lit])
    # Its power: a factor of 1.33 (eta instead of eta^2) or none is refused. The
    # check it replaces (median relative error > 0.25) let 1.33 through.
    for wrong in (1.33, 1.0):
        with pytest.raises(AssertionError):
            assert_eta_squared_apart(b[lit] * wrong, b[lit])
    # The viewer's relative error is |a - b| / (|b| + 0.01) (metrics.js): 0.7689 b / (b + 0.01).
    per_pixel = rel.mean(axis=-1)
    expected = (ETA2 - 1) * (b / (b + 1e-2)).mean(axis=-1)
    assert np.allclose(per_pixel[lit], expected[lit], rtol=1e-5), np.abs(per_pixel - expected)[lit].max()
    x, y = hover_centre(page, '#panels .panel[data-kind="diff"]')
    shown = float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value"))
    assert math.isclose(shown, per_pixel[y, x], rel_tol=1e-4, abs_tol=1e-6), (shown, per_pixel[y, x])
    shot(page, "#panels", "underwater-diff-eta.png")
    page.screenshot(path=artifact("underwater-diff-page.png"), full_page=True)


def js_exp(x: float) -> str:
    """x as JavaScript's x.toExponential(2) writes it: 1.23e-2."""
    mantissa, exponent = f"{x:.2e}".split("e")
    return f"{mantissa}e{int(exponent):+d}"


def test_progress_shows_the_estimate_with_its_interval_and_variance_only_for_pm(cornell_run, cluster, page):
    """Issue 13: the viewer's rel. error is the service's replica estimate with its 95%
    interval, and says "variance only" for pm, whose bias the estimate cannot see."""
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster, job_id)
    wait_synced(page, job_id)
    api = {r["name"]: r for r in cluster.job(job_id)["renders"]}
    rows = page.locator("#progress").evaluate(
        "t => [...t.tBodies[0].rows].map(r => ({...r.dataset, error: r.cells[r.cells.length - 1].textContent}))")
    for row in rows:
        r = api[row["render"]]
        low, high = r["rel_error_interval"]
        assert json.loads(row["relErrorInterval"]) == [low, high] and low <= r["rel_error"] <= high
        assert row["error"].startswith(f"{js_exp(r['rel_error'])} [{js_exp(low)}, {js_exp(high)}]"), row["error"]
        assert row["errorKind"] == r["error_kind"]
        assert row["error"].endswith("(variance only)") == (r["integrator"] == "pm")
