"""Fixtures of the viewer tests: real clusters (redis-server, a coordinator
serving web/, snell-worker processes) shared by the whole suite, Debian's
Chromium, and pages that run under the Content-Security-Policy of contract 3d:
every test fails if the page broke the policy."""
import json
from pathlib import Path

import pytest

from cluster import SCENES, Cluster
from viewer_browser import chromium
from viewer_page import CSP

WORKERS = 2


@pytest.fixture(scope="session")
def cluster(tmp_path_factory):
    """The cluster that renders: two workers of one thread each."""
    log_dir: Path = tmp_path_factory.mktemp("web-cluster")
    c = Cluster(log_dir, coordinators=1, workers=WORKERS, threads=1)
    try:
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="session")
def idle_cluster(tmp_path_factory):
    """A cluster without workers: what it is given stays queued."""
    c = Cluster(tmp_path_factory.mktemp("web-idle"), coordinators=1, workers=0)
    try:
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="session")
def done_job(cluster):
    """A small Cornell box with PT and PM, submitted through the API and rendered."""
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=48, height=40)
    r = cluster.submit({"scene": scene, "name": "cornell", "tile_size": 16, "renders": [
        {"name": "pt", "integrator": "pt", "spp": 16}, {"name": "pm", "integrator": "pm", "passes": 4}]})
    assert r.status_code == 201, r.text
    job = cluster.wait_job(r.json()["id"], 120)
    assert job["status"] == "done", job
    return job


@pytest.fixture(scope="session")
def browser():
    with chromium() as b:
        yield b


def _with_csp(route):
    """The document with the CSP of contract 3d, unless the coordinator sent one itself."""
    response = route.fetch()
    headers = dict(response.headers)
    headers.setdefault("content-security-policy", CSP)
    route.fulfill(response=response, headers=headers)


def _is_document(url: str) -> bool:
    path = url.split("#")[0].split("?")[0]
    return path.endswith("/") or path.endswith(".html")


@pytest.fixture
def page(browser, request):
    """A fresh page under the CSP; console messages are printed when a test fails,
    and any CSP violation fails the test."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    context.route(_is_document, _with_csp)
    context.add_init_script("window.__csp = []; document.addEventListener('securitypolicyviolation',"
                            " e => window.__csp.push(`${e.violatedDirective} ${e.blockedURI}`));")
    p = context.new_page()
    p.set_default_timeout(30_000)
    messages = []
    p.on("console", lambda m: messages.append(f"console.{m.type}: {m.text}"))
    p.on("pageerror", lambda e: messages.append(f"pageerror: {e}"))
    yield p
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print("\n".join(messages[-50:]))
    violations = p.evaluate("window.__csp ?? []") if not p.is_closed() else []
    context.close()
    assert violations == [], f"the page broke its Content-Security-Policy: {violations}"
