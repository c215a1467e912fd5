"""The viewer in Debian's Chromium against the real service: a redis-server, a
coordinator serving web/ and two snell-worker processes (tests/cluster.py).

The Cornell box is submitted once through the form (the `cornell_run` fixture
watches it while it renders); the tests after it look at that job. Images are
small (80x80, 64x48) so the module runs in well under two minutes on 2 cores.
Screenshots go to tests/artifacts/web/.
"""
import json
import math

import httpx
import numpy as np
import pytest

from cluster import SCENES, exr_from_bytes, wait_until
from viewer_browser import artifact, png_to_array

RES = 80              # Cornell box, pixels a side
TILE = 16             # 25 tiles per pass
PT_SPP = 32           # passes of 1, 2, 4, 8, 16 and 1 spp
PM_PASSES = 16        # of PM_PHOTONS photons each
PM_PHOTONS = 20000
JOB_TIMEOUT_S = 120   # bound of every wait for a job to end


# --- helpers ------------------------------------------------------------------

def open_viewer(page, url: str, job_id: str | None = None) -> None:
    page.goto(f"{url}/" + (f"#job={job_id}" if job_id else ""))
    page.wait_for_function("window.snellReady === true", timeout=15_000)


def wait_synced(page, job_id: str, timeout_s: float = JOB_TIMEOUT_S) -> None:
    """The job is final and every render's image is the one the API serves."""
    page.wait_for_function(
        "id => { const v = document.querySelector('#job-view');"
        " return v.dataset.jobId === id && v.dataset.synced === 'true'; }",
        arg=job_id, timeout=timeout_s * 1000)


def next_frames(page) -> None:
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def shot(page, selector: str, name: str) -> np.ndarray:
    png = page.locator(selector).screenshot()
    artifact(name).write_bytes(png)
    return png_to_array(png).astype(np.int32)


def lit_fraction(img: np.ndarray) -> float:
    """Share of pixels that are clearly image content (not black, not the panel fill)."""
    return float(np.mean(img.max(axis=-1) > 40))


def applied_tiles(page) -> int:
    return page.evaluate("window.snell.frameStats().feed?.applied ?? 0")


def hover_centre(page, panel_selector: str) -> tuple[int, int]:
    box = page.locator(panel_selector).bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_function("document.querySelector('#readout').dataset.x !== ''")
    next_frames(page)
    x = int(page.locator("#readout").get_attribute("data-x"))
    y = int(page.locator("#readout").get_attribute("data-y"))
    return x, y


def readout(page, render: str) -> dict:
    return page.locator(f'#readout tbody tr[data-render="{render}"]').evaluate("tr => ({...tr.dataset})")


def shown_matches(text: str, value: float) -> bool:
    """A value shown with 4 significant digits is within half a unit of its last digit."""
    shown = float(text)
    if value == 0:
        return shown == 0
    return abs(shown - value) <= 5e-4 * abs(value) * 1.0001


def srgb_byte(v: float) -> int:
    v = min(max(v, 0.0), 1.0)
    c = 12.92 * v if v <= 0.0031308 else 1.055 * v ** (1 / 2.4) - 0.055
    return round(255 * c)


def api_exr(cluster, job_id: str, render: str) -> np.ndarray:
    return cluster.exr(job_id, render)["rgb"]


def set_layout(page, layout: str, **picks) -> None:
    page.check(f'input[name="layout"][value="{layout}"]')
    for name, value in picks.items():
        page.select_option(f"#pick-{name}", value)


def fill_render_row(page, index: int, *, budget: str, value: float, integrator: str | None = None,
                    params: dict | None = None) -> None:
    row = page.locator(".render-row").nth(index)
    if integrator:
        row.locator(".r-integrator").select_option(integrator)
    row.locator(".r-budget-kind").select_option(budget)
    row.locator(".r-budget-value").fill(str(value))
    if params:
        row.locator("details").evaluate("d => d.open = true")
        for name, v in params.items():
            field = row.locator(f'[data-param="{name}"]')
            if isinstance(v, bool):
                field.select_option("true" if v else "false")
            else:
                field.fill(str(v))


# --- the Cornell box, submitted through the form and watched while it renders --------

@pytest.fixture(scope="module")
def cornell_run(cluster, browser):
    """Submit Cornell with PT and PM through the form; screenshot the canvas twice
    while the job runs, then once when it is done."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    try:
        open_viewer(page, cluster.url)
        page.select_option("#scene-source", "cornell")
        page.fill("#width", str(RES))
        page.fill("#height", str(RES))
        page.fill("#tile-size", str(TILE))
        fill_render_row(page, 0, budget="spp", value=PT_SPP)
        fill_render_row(page, 1, budget="passes", value=PM_PASSES, params={"photons_per_pass": PM_PHOTONS})
        with page.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as resp:
            page.click("#submit")
        assert resp.value.status == 201, resp.value.text()
        job_id = resp.value.json()["id"]
        page.wait_for_function("id => document.querySelector('#job-view').dataset.jobId === id", arg=job_id)

        # Two screenshots while the job runs, some tiles apart.
        wait_until(lambda: applied_tiles(page) >= 4, 60, "the first tiles in the viewer")
        first_applied = applied_tiles(page)
        first = shot(page, "#panels", "cornell-running-1.png")
        final_in_page = "['done', 'failed', 'cancelled'].includes(document.querySelector('#job-view').dataset.status)"
        wait_until(lambda: applied_tiles(page) >= first_applied + 12 or page.evaluate(final_in_page), 60,
                   "more tiles in the viewer")
        second = shot(page, "#panels", "cornell-running-2.png")
        status_at_second = cluster.job(job_id)["status"]

        final = cluster.wait_job(job_id, JOB_TIMEOUT_S)
        wait_synced(page, job_id)
        done = shot(page, "#panels", "cornell-done.png")
        page.screenshot(path=artifact("cornell-page.png"), full_page=True)
        yield {"job_id": job_id, "first": first, "second": second, "done": done,
               "status_at_second": status_at_second, "final": final}
    finally:
        context.close()


def test_form_submission_shows_tiles_before_the_job_is_done(cornell_run):
    assert cornell_run["status_at_second"] in ("queued", "running"), "the job ended before the second screenshot"
    first, second = cornell_run["first"], cornell_run["second"]
    changed = np.mean(np.abs(first - second).max(axis=-1) > 8)
    assert changed > 0.01, f"the canvas did not change between the two screenshots ({changed:.4f} of pixels)"
    assert lit_fraction(second) > 0.10, "the canvas is blank during the render"
    assert cornell_run["final"]["status"] == "done", cornell_run["final"]


def test_done_job_shows_both_renders_side_by_side_and_the_readout_matches_the_exr(cornell_run, cluster, page,
                                                                                   tmp_path):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster.url, job_id)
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

    # Each render's download is the EXR the API serves.
    for name in ("pt", "pm"):
        href = page.locator(f'#downloads a[data-render="{name}"]').get_attribute("href")
        data = httpx.get(href, timeout=30).content
        assert np.array_equal(exr_from_bytes(data, tmp_path)["rgb"], exrs[name])


def test_pan_and_zoom_are_shared_and_the_split_overlays_two_renders(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster.url, job_id)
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
    open_viewer(page, cluster.url, job_id)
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


def test_difference_of_a_render_against_itself_is_zero(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster.url, job_id)
    wait_synced(page, job_id)
    set_layout(page, "diff", a="pm", ref="pm")
    page.wait_for_function("() => { const d = document.querySelector('#diff-stats').dataset;"
                           " return d.a === 'pm' && d.ref === 'pm'; }")
    stats = page.locator("#diff-stats").evaluate("e => ({...e.dataset})")
    assert float(stats["meanRelativeError"]) == 0 and float(stats["max"]) == 0, stats
    x, y = hover_centre(page, '#panels .panel[data-kind="diff"]')
    assert float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value")) == 0
    img = shot(page, '#panels .panel[data-kind="diff"]', "cornell-diff-self.png")
    # The image is one colour, the colour of zero (viridis' first, 68 1 84).
    zero = np.all(np.abs(img - np.array([68, 1, 84])) <= 2, axis=-1)
    rows, cols = np.nonzero(zero)
    image = zero[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    assert image.size > 0.4 * zero.size and image.mean() > 0.999, (image.size / zero.size, image.mean())


def test_convergence_chart_has_a_falling_curve_per_render(cornell_run, cluster, page):
    job_id = cornell_run["job_id"]
    open_viewer(page, cluster.url, job_id)
    wait_synced(page, job_id)
    page.wait_for_function("() => JSON.parse(document.querySelector('#chart').dataset.series)"
                           ".every(s => s.points >= 3)", timeout=10_000)
    series = json.loads(page.locator("#chart").get_attribute("data-series"))
    assert [s["render"] for s in series] == ["pt", "pm"]
    for s in series:
        history = httpx.get(f"{cluster.url}/api/v1/jobs/{job_id}/renders/{s['render']}/history").json()["points"]
        usable = [p for p in history if p["rel_error"] and p["elapsed_s"] > 0]
        assert s["points"] == len(usable), (s, len(usable))
        assert s["last"] < s["first"], f"{s['render']}: the error did not fall ({s})"
        assert s["last_s"] > s["first_s"]
    # uPlot drew it: one legend entry per render beside the x series.
    assert page.locator("#chart .u-legend .u-series").count() == 3
    shot(page, "#chart", "cornell-convergence.png")


# --- underwater: PT against PT without the eta^2 scaling -----------------------------

def test_difference_of_pt_against_pt_without_eta_scaling_is_large_under_water(cluster, page):
    open_viewer(page, cluster.url)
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
    # Every lit pixel under water was lit through the surface: there the two differ by about 1.33^2.
    lit = b.mean(axis=-1) > 0.02
    per_pixel = rel.mean(axis=-1)
    assert lit.mean() > 0.5, "the underwater image is mostly black"
    assert np.median(per_pixel[lit]) > 0.25, np.median(per_pixel[lit])
    assert float(stats["meanRelativeError"]) > 0.2, stats
    x, y = hover_centre(page, '#panels .panel[data-kind="diff"]')
    shown = float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value"))
    assert math.isclose(shown, per_pixel[y, x], rel_tol=1e-4, abs_tol=1e-6), (shown, per_pixel[y, x])
    shot(page, "#panels", "underwater-diff-eta.png")
    page.screenshot(path=artifact("underwater-diff-page.png"), full_page=True)


# --- errors ----------------------------------------------------------------------------

TRIANGLE_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def upload_case(name: str, tmp_path):
    """(scene, mesh files, expected field) of one bad upload; a str scene is the file's text."""
    if name == "not_json":
        return '{"shapes": [', [], "scene"
    if name == "bad_ior":
        scene = json.loads((SCENES / "underwater.json").read_text())
        water = next(i for i, s in enumerate(scene["shapes"]) if "dielectric" in s.get("material", {}))
        scene["shapes"][water]["material"]["dielectric"]["ior"] = -1
        return scene, [], f"scene.shapes[{water}].material.dielectric.ior"
    if name == "unknown_field":
        scene = json.loads((SCENES / "cornell.json").read_text())
        scene["shapes"][2]["material"]["diffuse"]["albedo"] = [1, 1, 1]
        return scene, [], "scene.shapes[2].material.diffuse.albedo"
    scene = {"camera": {"width": 32, "height": 32, "position": [0.3, 0.3, 2]},
             "shapes": [{"mesh": {"file": "tri.obj"}}], "lights": [{"environment": {}}]}
    if name == "mesh_not_uploaded":
        return scene, [], "scene.shapes[0].mesh.file"
    other = tmp_path / "other.obj"
    other.write_bytes(TRIANGLE_OBJ)
    tri = tmp_path / "tri.obj"
    tri.write_bytes(TRIANGLE_OBJ)
    return scene, [tri, other], "upload"


@pytest.mark.parametrize("case", ["not_json", "bad_ior", "unknown_field", "mesh_not_uploaded", "extra_mesh"])
def test_bad_upload_shows_the_field_path_error(case, cluster, page, tmp_path):
    scene, meshes, field = upload_case(case, tmp_path)
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(scene if isinstance(scene, str) else json.dumps(scene))
    open_viewer(page, cluster.url)
    page.select_option("#scene-source", "__upload__")
    page.set_input_files("#scene-file", str(scene_file))
    if meshes:
        page.set_input_files("#mesh-files", [str(m) for m in meshes])
    with page.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as resp:
        page.click("#submit")
    assert 400 <= resp.value.status < 500
    detail = resp.value.json()["detail"]
    assert detail["field"] == field, detail
    box = page.locator("#submit-error")
    box.wait_for(state="visible")
    assert box.text_content() == f"{detail['field']}: {detail['message']}"
    assert box.get_attribute("data-field") == field
    page.screenshot(path=artifact(f"bad-upload-{case}.png"), full_page=True)


def test_uploaded_scene_with_its_mesh_renders(cluster, page, tmp_path):
    scene = {"camera": {"width": 32, "height": 32, "position": [0.3, 0.3, 2], "look_at": [0.3, 0.3, 0]},
             "shapes": [{"mesh": {"file": "tri.obj"}}], "lights": [{"environment": {}}]}
    (tmp_path / "scene.json").write_text(json.dumps(scene))
    (tmp_path / "tri.obj").write_bytes(TRIANGLE_OBJ)
    open_viewer(page, cluster.url)
    page.select_option("#scene-source", "__upload__")
    page.set_input_files("#scene-file", str(tmp_path / "scene.json"))
    page.set_input_files("#mesh-files", str(tmp_path / "tri.obj"))
    page.locator(".render-row").nth(1).locator(".r-remove").click()
    fill_render_row(page, 0, budget="spp", value=4)
    with page.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as resp:
        page.click("#submit")
    assert resp.value.status == 201, resp.value.text()
    job_id = resp.value.json()["id"]
    assert cluster.wait_job(job_id, JOB_TIMEOUT_S)["status"] == "done"
    wait_synced(page, job_id)
    img = shot(page, '#panels .panel[data-render="pt"]', "upload-mesh.png")
    assert lit_fraction(img) > 0.2


def test_an_api_error_is_shown_not_a_blank_page(cluster, page):
    missing = "0123456789abcdef"  # well formed, never submitted
    open_viewer(page, cluster.url, missing)
    banner = page.locator("#error-banner")
    banner.wait_for(state="visible")
    text = page.locator("#error-text").text_content()
    r = httpx.get(f"{cluster.url}/api/v1/jobs/{missing}")
    assert r.status_code == 404
    detail = r.json()["detail"]
    assert text == (f"{detail['field']}: {detail['message']}" if detail["field"] else detail["message"])
    page.screenshot(path=artifact("api-error.png"), full_page=True)


def test_cancel_from_the_job_list(cluster, page):
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=64, height=64)
    r = cluster.submit({"scene": scene, "renders": [{"name": "pt", "integrator": "pt", "time_budget_s": 120}],
                        "tile_size": TILE})
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    open_viewer(page, cluster.url, job_id)
    item = page.locator(f'#jobs li[data-job-id="{job_id}"]')
    item.wait_for()
    item.locator(".job-cancel").click()
    page.wait_for_function("id => document.querySelector(`#jobs li[data-job-id=\"${id}\"]`)?.dataset.status"
                           " === 'cancelled'", arg=job_id, timeout=15_000)
    assert cluster.job(job_id)["status"] == "cancelled"
    assert item.locator(".job-cancel").is_hidden()  # a final job has nothing to cancel
    page.wait_for_function("() => document.querySelector('#job-view').dataset.status === 'cancelled'")
    page.screenshot(path=artifact("cancelled.png"), full_page=True)
