"""What the viewer tests do with a page: open the viewer with a token, wait for
it, read its hooks (stable data attributes, window.snell), take screenshots."""
import numpy as np

from viewer_browser import CSP, artifact, png_to_array  # noqa: F401  (CSP: re-exported for the tests)
JOB_TIMEOUT_S = 120   # bound of every wait for a job to end


def open_viewer(page, cluster, job_id: str | None = None, who: str | None = "alice") -> None:
    """The viewer with a principal's token in the fragment (as `make run` prints it)."""
    fragment = "&".join(p for p in (f"token={cluster.tokens[who]}" if who else "", f"job={job_id}" if job_id else "") if p)
    page.goto(f"{cluster.url}/" + (f"#{fragment}" if fragment else ""))
    page.wait_for_function("() => window.snellReady === true", timeout=15_000)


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


def hover(page, panel_selector: str, fx: float = 0.5, fy: float = 0.5) -> tuple[int, int]:
    """Move the mouse to a point of a panel; returns the image pixel the readout shows."""
    box = page.locator(panel_selector).bounding_box()
    page.mouse.move(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
    page.wait_for_function("() => document.querySelector('#readout').dataset.x !== ''")
    next_frames(page)
    r = page.locator("#readout")
    return int(r.get_attribute("data-x")), int(r.get_attribute("data-y"))


def hover_centre(page, panel_selector: str) -> tuple[int, int]:
    return hover(page, panel_selector)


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


def submit_form(page) -> dict:
    """Click Render; returns the API's answer {status, body}."""
    with page.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as resp:
        page.click("#submit")
    return {"status": resp.value.status, "body": resp.value.json()}
