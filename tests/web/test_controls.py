"""The display controls, read back from the page and checked against the EXRs
the API serves, with numpy: histograms, channels under the cursor, tone maps
with exposure, offset and gamma, false colour with its range and ticks, keys,
values printed in pixels, and an external reference EXR."""
import json
import math

import numpy as np
import pytest

from viewer_browser import artifact, rgb_exr_bytes
from viewer_page import hover, next_frames, open_viewer, readout, set_layout, shot, shown_matches, wait_synced


@pytest.fixture
def job_page(page, cluster, done_job):
    open_viewer(page, cluster, done_job["id"])
    wait_synced(page, done_job["id"])
    return page


@pytest.fixture(scope="module")
def exrs(cluster, done_job):
    return {name: cluster.exr(done_job["id"], name) for name in ("pt", "pm")}


def lum(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance in double, in the viewer's operation order."""
    v = rgb.astype(np.float64)
    return 0.2126 * v[..., 0] + 0.7152 * v[..., 1] + 0.0722 * v[..., 2]


def numpy_histogram(values: np.ndarray, lo: int, hi: int, bins: int = 64) -> tuple[np.ndarray, int, int]:
    """(counts, below, nonpositive) with the viewer's rule: bin floor((log2 L - lo) / (hi - lo) * bins)."""
    flat = lum(values).ravel()
    ok = (flat > 0) & np.isfinite(flat)
    k = np.floor((np.log2(flat[ok]) - lo) * (bins / (hi - lo))).astype(np.int64)
    counts = np.bincount(np.minimum(k[k >= 0], bins - 1), minlength=bins)
    return counts, int((k < 0).sum()), int((~ok).sum())


def histogram(page, image: str, channel: str) -> dict:
    sel = f'#histograms .histogram[data-image="{image}"]'
    page.wait_for_function("([sel, ch]) => { const e = document.querySelector(sel);"
                           " return e && e.dataset.channel === ch && e.dataset.lo !== ''; }", arg=[sel, channel])
    d = page.locator(sel).evaluate("e => ({...e.dataset})")
    return {"stride": int(d["stride"]), "lo": int(d["lo"]), "hi": int(d["hi"]), "counts": json.loads(d["counts"]), "below": int(d["below"]),
            "nonpositive": int(d["nonpositive"]), "display": (float(d["displayLo"]), float(d["displayHi"]))}


def test_histogram_bin_counts_match_numpy_on_the_same_exr(job_page, exrs):
    page = job_page
    for channel, values in (("rgb", lambda e: e["rgb"]), ("variance", lambda e: e["variance"])):
        page.select_option("#channel", channel)
        for name in ("pt", "pm"):
            h = histogram(page, name, channel)
            assert h["stride"] == 1, "a small image is counted pixel by pixel"
            v = values(exrs[name])
            positive = lum(v)[lum(v) > 0]
            assert h["hi"] == math.ceil(math.log2(positive.max())), (name, channel, h["hi"])
            counts, below, nonpositive = numpy_histogram(v, h["lo"], h["hi"])
            # Math.log2 and numpy's log2 are both correctly rounded here; a value exactly on a
            # bin edge could still land one bin over, so the comparison allows none: equal counts.
            assert h["counts"] == counts.tolist(), (name, channel)
            assert (h["below"], h["nonpositive"]) == (below, nonpositive)
    shot(page, "#histograms", "histograms.png")


def test_the_histogram_marks_the_display_range_and_follows_exposure(job_page):
    page = job_page
    lo, hi = histogram(page, "pt", "rgb")["display"]
    # sRGB at exposure 0: full white from 1 down to the last byte step; black below 0.5/255 of the curve.
    assert -0.01 < hi < 0 and -14 < lo < -11, (lo, hi)
    page.fill("#exposure", "2")
    page.wait_for_function("() => document.querySelector('#histograms .histogram').dataset.displayHi !== '%r'" % hi)
    lo2, hi2 = histogram(page, "pt", "rgb")["display"]
    assert math.isclose(lo2, lo - 2, abs_tol=1e-9) and math.isclose(hi2, hi - 2, abs_tol=1e-9)
    page.select_option("#tonemap", "falsecolor")
    page.fill("#fc-lo", "-6")
    page.fill("#fc-hi", "3")
    page.locator("#fc-hi").dispatch_event("change")
    page.wait_for_function("() => document.querySelector('#histograms .histogram').dataset.displayLo === '-8'")
    assert histogram(page, "pt", "rgb")["display"] == (-8.0, 1.0)


@pytest.mark.parametrize("channel", ["luminance", "variance", "rsd", "samples", "error"])
def test_channel_values_under_the_cursor_match_the_exr(channel, job_page, exrs):
    page = job_page
    page.select_option("#channel", channel)
    page.wait_for_function("ch => document.querySelector('#readout').dataset.channel === ch", arg=channel)
    for fx, fy in ((0.5, 0.5), (0.4, 0.6)):
        x, y = hover(page, '#panels .panel[data-render="pt"]', fx, fy)
        # Every render's row has values: a channel the images lacked is fetched again with them.
        page.wait_for_function("() => ['pt', 'pm'].every(n => { const r = document.querySelector("
                               "`#readout tr[data-render=\"${n}\"]`); return r && JSON.parse(r.dataset.values) !== null; })")
        for name in ("pt", "pm"):
            e = exrs[name]
            rgb, var = e["rgb"][y, x].astype(np.float64), e["variance"][y, x].astype(np.float64)
            want = {"luminance": [lum(e["rgb"][y, x])], "variance": var, "samples": [e["samples"][y, x]],
                    "rsd": np.where(rgb != 0, np.sqrt(var) / np.abs(np.where(rgb != 0, rgb, 1)), 0),
                    "error": [e["error"][y, x]]}[channel]
            got = json.loads(readout(page, name)["values"])
            assert np.allclose(got, want, rtol=1e-6, atol=0), (channel, name, x, y, got, list(want))
    assert float(page.locator('#readout tr[data-render="pt"]').get_attribute("data-r")) > 0 or channel == "rsd"
    if channel == "error":  # the replicas' spread of a pixel of a converging render: not zero
        assert json.loads(readout(page, "pt")["values"])[0] > 0


VIRIDIS = [(68, 1, 84), (71, 45, 123), (59, 82, 139), (44, 114, 142), (33, 145, 140), (39, 173, 129),
           (92, 200, 99), (170, 220, 50), (253, 231, 37)]


def viridis(k: int) -> list[int]:
    """Entry k of the viewer's 256-entry table, linear between matplotlib's nine stops."""
    t = k / 255 * 8
    i = min(int(t), 7)
    f = t - i
    return [math.floor(VIRIDIS[i][c] * (1 - f) + VIRIDIS[i + 1][c] * f + 0.5) for c in range(3)]


def srgb(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def filmic(x: float) -> float:
    x = max(x, 0.0)
    return min(1.0, x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14))


TONE_CASES = {
    "srgb_offset": ({"#tonemap": "srgb", "#exposure": "1", "#offset": "0.05"}, lambda v: srgb(2 * v + 0.05)),
    "gamma": ({"#tonemap": "gamma", "#gamma": "1.8", "#offset": "-0.02"},
              lambda v: min(1, max(0, v - 0.02)) ** (1 / 1.8)),
    "filmic": ({"#tonemap": "filmic", "#exposure": "1.5"}, lambda v: srgb(filmic(2 ** 1.5 * v))),
}


@pytest.mark.parametrize("case", list(TONE_CASES))
def test_tone_maps_with_exposure_offset_and_gamma_show_the_expected_bytes(case, job_page, exrs):
    page = job_page
    controls, curve = TONE_CASES[case]
    for sel, value in controls.items():
        if sel == "#tonemap":
            page.select_option(sel, value)
        else:
            page.fill(sel, value)
    next_frames(page)
    for fx, fy in ((0.5, 0.5), (0.4, 0.6), (0.55, 0.4)):
        x, y = hover(page, '#panels .panel[data-render="pt"]', fx, fy)
        shown = [int(v) for v in readout(page, "pt")["display"].split(",")]
        want = [round(255 * curve(float(v))) for v in exrs["pt"]["rgb"][y, x]]
        assert all(abs(s - w) <= 1 for s, w in zip(shown, want)), (case, x, y, shown, want)  # one byte: the LUT
    shot(page, '#panels .panel[data-render="pt"]', f"tonemap-{case}.png")


def test_false_colour_takes_its_range_and_shows_ticks(job_page, exrs):
    """#14: the false-colour range was fixed, and had no ticks."""
    page = job_page
    page.select_option("#tonemap", "falsecolor")
    page.fill("#fc-lo", "-6")
    page.fill("#fc-hi", "2")
    page.locator("#fc-hi").dispatch_event("change")
    page.wait_for_function("() => document.querySelector('#fc-ticks').dataset.ticks === '[-6,-5,-4,-3,-2,-1,0,1,2]'")
    ticks = page.locator("#fc-ticks .tick")
    assert ticks.count() == 9
    centres = [(lambda b: b["x"] + b["width"] / 2)(t.bounding_box()) for t in ticks.all()]
    assert centres == sorted(centres) and np.ptp(np.diff(centres)) < 1.5, ("evenly spaced, left to right", centres)
    assert ticks.nth(6).text_content() == "20"  # 2 with a superscript 0
    for fx, fy in ((0.5, 0.5), (0.4, 0.6)):
        x, y = hover(page, '#panels .panel[data-render="pt"]', fx, fy)
        shown = [int(v) for v in readout(page, "pt")["display"].split(",")]
        l = float(lum(exrs["pt"]["rgb"][y, x]))
        k = round(min(1, max(0, (math.log2(l) + 6) / 8)) * 255) if l > 0 else 0
        assert shown in (viridis(max(0, k - 1)), viridis(k), viridis(min(255, k + 1))), (x, y, shown, viridis(k))
    page.locator("#falsecolor-legend").screenshot(path=artifact("falsecolor-legend.png"))


def test_keys_flip_step_expose_zoom_and_show_help(job_page):
    page = job_page
    body = page.locator("body")
    body.press("?")
    assert page.locator("#help").is_visible()
    body.press("Escape")
    assert not page.locator("#help").is_visible()
    body.press("1")  # single
    page.wait_for_function("() => document.querySelectorAll('#panels .panel').length === 1")
    assert page.locator("#panels .panel").get_attribute("data-render") == "pt"
    body.press("x")  # A/B flip
    page.wait_for_function("() => document.querySelector('#panels .panel').dataset.render === 'pm'")
    assert (page.input_value("#pick-a"), page.input_value("#pick-b")) == ("pm", "pt")
    body.press("]")
    page.wait_for_function("() => document.querySelector('#panels .panel').dataset.render === 'pt'")
    body.press("[")
    page.wait_for_function("() => document.querySelector('#panels .panel').dataset.render === 'pm'")
    body.press("e")
    body.press("e")
    body.press("E")
    assert page.locator("#exposure-value").text_content() == "0.5"
    body.press("0")  # 1:1
    page.wait_for_function("() => document.querySelector('#zoom').dataset.zoom === '1'")
    assert page.locator("#zoom").text_content() == "1×"
    body.press("+")
    body.press("+")
    page.wait_for_function("() => document.querySelector('#zoom').dataset.zoom === '4'")
    assert page.locator("#zoom").text_content() == "4×"
    body.press("f")
    page.wait_for_function("() => document.querySelector('#zoom').dataset.zoom !== '4'")
    v = page.evaluate("window.snell.view()")
    assert math.isclose(v["zoom"], min(v["panels"][0]["width"] / 48, v["panels"][0]["height"] / 40))
    body.press("4")
    page.wait_for_function("() => document.querySelectorAll('#panels .panel').length === 3")
    page.select_option("#pick-ref", "pt")
    assert page.input_value("#pick-a") == "pm"
    body.press("x")  # in the difference view, A and the reference
    assert (page.input_value("#pick-a"), page.input_value("#pick-ref")) == ("pt", "pm")
    body.press("c")
    assert page.input_value("#channel") == "luminance"
    page.fill("#width", "12")  # typing into a field is not a shortcut
    assert page.input_value("#channel") == "luminance"


def test_pixel_values_are_printed_inside_pixels_from_32x(job_page, exrs):
    page = job_page
    body = page.locator("body")
    set_layout(page, "single")
    body.press("0")
    for _ in range(4):
        body.press("+")
    next_frames(page)
    assert page.evaluate("window.snell.view().cssZoom") == 16
    assert page.evaluate("window.snell.pixelLabels()") == []
    body.press("+")
    next_frames(page)
    labels = page.evaluate("window.snell.pixelLabels()")
    assert len(labels) >= 20, len(labels)
    for lab in labels:
        want = exrs[lab["render"]]["rgb"][lab["y"], lab["x"]]
        assert all(shown_matches(t, float(v)) for t, v in zip(lab["lines"], want)), (lab, want)
    shot(page, "#panels", "pixel-values-32x.png")


def test_an_external_reference_drives_the_difference_view_and_its_metrics(job_page, exrs, tmp_path):
    page = job_page
    rng = np.random.default_rng(3)
    ref = (exrs["pm"]["rgb"] * rng.uniform(0.9, 1.2, exrs["pm"]["rgb"].shape)).astype(np.float32)
    (tmp_path / "ref.exr").write_bytes(rgb_exr_bytes(ref))
    ref = ref.astype(np.float16).astype(np.float64)  # what the half-float file holds
    page.set_input_files("#reference-file", str(tmp_path / "ref.exr"))
    page.wait_for_function("() => document.querySelector('#reference-info').dataset.name === 'ref.exr'")
    set_layout(page, "diff")
    assert page.input_value("#pick-ref") == "@reference"
    page.wait_for_function("() => document.querySelector('#diff-stats').dataset.ref === '@reference'")
    stats = page.locator("#diff-stats").evaluate("e => ({...e.dataset})")
    a = exrs["pt"]["rgb"].astype(np.float64)
    rel = np.abs(a - ref) / (np.abs(ref) + 1e-2)
    assert math.isclose(float(stats["meanRelativeError"]), rel.mean(), rel_tol=1e-6), (stats, rel.mean())
    measured = json.loads(page.locator("#reference-info").get_attribute("data-rel-mse"))
    for name in ("pt", "pm"):
        m, r = exrs[name]["rgb"].astype(np.float64).mean(axis=-1), ref.mean(axis=-1)
        want = float(np.mean((m - r) ** 2 / (r * r + 1e-2)))
        assert math.isclose(measured[name], want, rel_tol=1e-6), (name, measured, want)
    x, y = hover(page, '#panels .panel[data-kind="diff"]')
    shown = float(page.locator('#readout tr[data-render="difference"]').get_attribute("data-value"))
    assert math.isclose(shown, rel[y, x].mean(), rel_tol=1e-5), (shown, rel[y, x].mean())
    page.wait_for_function("() => JSON.parse(document.querySelector('#chart').dataset.series)"
                           ".filter(s => s.kind === 'measured').length === 2")
    shot(page, "#panels", "reference-diff.png")

    # A reference of another size is refused, saying both sizes.
    (tmp_path / "small.exr").write_bytes(rgb_exr_bytes(np.ones((8, 8, 3), np.float32)))
    page.locator("#reference-clear").click()
    page.set_input_files("#reference-file", str(tmp_path / "small.exr"))
    page.wait_for_function("() => document.querySelector('#reference-info').classList.contains('form-error')")
    assert "8×8" in page.locator("#reference-info").text_content()
    assert "48×40" in page.locator("#reference-info").text_content()
