"""The job list, the address fragment and the token, against a cluster without
workers (what it is given stays queued), in Chromium under the CSP."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

from cluster import SCENES
from viewer_browser import ROOT
from viewer_page import CSP, open_viewer, shot, wait_synced


def submit(cluster, name: str, who: str = "alice", size: int = 32) -> dict:
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=size, height=size)
    r = cluster.submit({"scene": scene, "name": name, "tile_size": 16,
                        "renders": [{"name": "pt", "integrator": "pt", "spp": 4}]}, who=who)
    assert r.status_code == 201, r.text
    return r.json()


def job_view_id(page) -> str:
    return page.locator("#job-view").get_attribute("data-job-id")


def test_without_a_job_in_the_address_the_newest_running_job_opens(idle_cluster, page):
    """#14: the job `make run` submits was not opened by the URL it prints."""
    submit(idle_cluster, "older")
    newest = submit(idle_cluster, "underwater")
    open_viewer(page, idle_cluster)
    page.wait_for_function("id => document.querySelector('#job-view').dataset.jobId === id", arg=newest["id"])
    assert page.evaluate("location.hash") == f"#job={newest['id']}"


def test_job_list_entries_name_their_scene(idle_cluster, page):
    """#14: entries showed an id and a size, but no scene name."""
    job = submit(idle_cluster, "glass")
    open_viewer(page, idle_cluster, job["id"])
    entry = page.locator(f'#jobs li[data-job-id="{job["id"]}"]')
    assert entry.locator(".job-name").text_content() == "glass"
    assert page.locator("#job-title").text_content().startswith("glass · ")


def test_changing_the_job_in_the_address_opens_it(idle_cluster, page):
    """#14: changing #job= in an open tab did nothing."""
    a, b = submit(idle_cluster, "a"), submit(idle_cluster, "b")
    open_viewer(page, idle_cluster, a["id"])
    page.wait_for_function("id => document.querySelector('#job-view').dataset.jobId === id", arg=a["id"])
    page.evaluate(f"location.hash = '#job={b['id']}'")
    page.wait_for_function("() => document.querySelector('#job-title').textContent.startsWith('b · ')")
    assert job_view_id(page) == b["id"]


def test_a_queued_render_says_it_is_waiting_over_a_checkerboard(idle_cluster, page):
    """#14: a queued render's panel was plain black."""
    job = submit(idle_cluster, "queued")
    open_viewer(page, idle_cluster, job["id"])
    panel = page.locator('#panels .panel[data-render="pt"]')
    page.wait_for_function("() => document.querySelector('#panels .panel[data-render=\"pt\"]')?.dataset.waiting === 'true'")
    status = idle_cluster.job(job["id"])["renders"][0]["status"]
    assert panel.locator(".panel-note").text_content() == f"pt: {status}, no tiles yet"
    img = shot(page, '#panels .panel[data-render="pt"] canvas', "queued.png")
    # Inside the image: the two greys of the checkerboard, about half each; nothing black.
    box = page.evaluate("window.snell.view()")
    h, w = img.shape[:2]
    s = int(32 * box["zoom"])
    inside = img[h // 2 - s // 2 + 2:h // 2 + s // 2 - 2, w // 2 - s // 2 + 2:w // 2 + s // 2 - 2].reshape(-1, 3)
    dark, light = np.all(inside == [40, 40, 46], axis=1).mean(), np.all(inside == [58, 58, 64], axis=1).mean()
    assert dark + light > 0.95 and 0.3 < dark < 0.7, (dark, light)


def test_the_token_leaves_the_address_and_goes_with_every_request(idle_cluster, page):
    job = submit(idle_cluster, "token")
    api = []
    page.on("request", lambda r: api.append(r) if "/api/v1/" in r.url or r.url.endswith("openapi.json") else None)
    open_viewer(page, idle_cluster, job["id"])
    page.wait_for_function("() => document.querySelector('#job-view').dataset.status !== ''")
    page.wait_for_timeout(300)  # the event stream's request starts after the job is read
    assert page.evaluate("location.hash") == f"#job={job['id']}", "the token left the address bar"
    assert page.evaluate("sessionStorage.getItem('snell.token')") == idle_cluster.tokens["alice"]
    urls = {r.url.split("/api/v1/")[-1] for r in api}
    assert f"jobs/{job['id']}/events" in urls and "jobs" in urls and "params" in urls, urls
    for r in api:
        assert r.headers.get("authorization") == f"Bearer {idle_cluster.tokens['alice']}", r.url
        assert idle_cluster.tokens["alice"] not in r.url


def test_without_a_token_the_viewer_asks_for_one(idle_cluster, page):
    page.goto(f"{idle_cluster.url}/")
    dialog = page.locator("#token-dialog")
    dialog.wait_for(state="visible")
    page.fill("#token-input", idle_cluster.tokens["bob"])
    with page.expect_request(lambda r: r.url.endswith("/api/v1/jobs")) as listing:
        page.click("#token-ok")
    assert listing.value.headers.get("authorization") == f"Bearer {idle_cluster.tokens['bob']}"
    page.wait_for_function("() => window.snellReady === true")
    assert page.evaluate("sessionStorage.getItem('snell.token')") == idle_cluster.tokens["bob"]


def test_the_viewer_runs_under_the_csp_of_contract_3d(idle_cluster, page):
    """The pages have no inline script, handler or style; under the policy the page
    starts, decodes EXRs in its blob: workers, and breaks no directive (the page
    fixture fails any test whose page did)."""
    for html in sorted((ROOT / "web").glob("*.html")):
        text = html.read_text()
        assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>(?!\s*</script>)", text), f"{html.name}: inline script"
        assert not re.search(r"\son[a-z]+\s*=", text), f"{html.name}: inline event handler"
        assert not re.search(r"\sstyle\s*=", text), f"{html.name}: inline style"
    with page.expect_response(lambda r: r.url.rstrip("/").endswith(str(idle_cluster.coordinator.http_port))
                              or r.url.endswith("/#") or r.url.split("#")[0].endswith("/")) as doc:
        open_viewer(page, idle_cluster)
    assert doc.value.headers["content-security-policy"].startswith("default-src 'self'")
    page.wait_for_function("() => window.snell.frameStats().decoder !== 'starting'")
    assert page.evaluate("window.snell.frameStats().decoder") == "workers"


def test_a_rejected_token_is_asked_for_again(idle_cluster, page):
    """A 401 from the API opens the token dialog with the service's reason; the
    request it stopped is made again with the new token."""
    job = submit(idle_cluster, "asked")
    page.goto(f"{idle_cluster.url}/#token=not-a-token&job={job['id']}")
    dialog = page.locator("#token-dialog")
    dialog.wait_for(state="visible")
    assert page.locator("#token-reason").text_content() != ""
    page.fill("#token-input", idle_cluster.tokens["alice"])
    page.click("#token-ok")
    page.wait_for_function("() => window.snellReady === true")
    page.wait_for_function("id => document.querySelector('#job-title').title === id", arg=job["id"])
    assert page.evaluate("sessionStorage.getItem('snell.token')") == idle_cluster.tokens["alice"]
    assert page.locator("#error-banner").is_hidden()


def test_owners_show_for_an_admin_and_another_users_job_is_not_found(idle_cluster, page):
    job = submit(idle_cluster, "alice's", who="alice")
    open_viewer(page, idle_cluster, job["id"], who="admin")
    entry = page.locator(f'#jobs li[data-job-id="{job["id"]}"]')
    entry.wait_for()
    assert entry.locator(".job-owner").text_content() == "alice"
    assert page.locator("#workers-card").is_visible(), "an admin sees the workers"

    other = page.context.new_page()
    open_viewer(other, idle_cluster, job["id"], who="bob")
    other.locator("#error-banner").wait_for(state="visible")
    assert other.locator(f'#jobs li[data-job-id="{job["id"]}"]').count() == 0
    assert other.locator("#workers-card").is_hidden(), "a user does not"
    own = page.context.new_page()
    open_viewer(own, idle_cluster, job["id"], who="alice")
    own.locator(f'#jobs li[data-job-id="{job["id"]}"]').wait_for()
    assert own.locator(f'#jobs li[data-job-id="{job["id"]}"] .job-owner').is_hidden(), "a user's own jobs need no owner"
